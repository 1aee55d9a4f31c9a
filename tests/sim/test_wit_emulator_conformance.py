"""Conformance: the PyPI `witmotion` package's own IMU client (pyserial + its reader thread) on a pty served by
the emulator: it decodes the stream, and its configuration commands (rate, content, save) take effect.

Real time and a real pty: generous waits, no timing asserts.
"""

from __future__ import annotations

import asyncio
import threading
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

from aet_rt.config import load_config
from aet_rt.sim.backend import make_imu, serve_on_pty, wit_on_pty
from aet_rt.sim.imu.device import ImuNoise
from aet_rt.sim.world import World
from tests.external import require_module

witmotion = require_module("witmotion")

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"


class Inbox:
    """Messages from the client's reader thread, with a way to wait for more."""

    def __init__(self) -> None:
        self.messages: list[Any] = []
        self._cond = threading.Condition()

    def __call__(self, msg: Any) -> None:
        with self._cond:
            self.messages.append(msg)
            self._cond.notify_all()

    def wait_for(self, count: int, timeout: float = 10.0) -> list[Any]:
        with self._cond:
            start = len(self.messages)
            self._cond.wait_for(lambda: len(self.messages) >= start + count, timeout)
            return self.messages[start:]


def _session(path: str, baud: int) -> dict[str, Any]:
    imu = witmotion.IMU(path, baudrate=baud)
    inbox = Inbox()
    imu.subscribe(inbox)
    seen: dict[str, Any] = {}
    try:
        seen["first"] = inbox.wait_for(40)
        seen["angle"] = imu.get_angle()
        seen["quaternion"] = imu.get_quaternion()
        imu.set_update_rate(50)
        imu.set_messages_enabled({witmotion.protocol.AngleMessage})
        imu.save_configuration()
        inbox.wait_for(10)  # let the old content drain
        seen["after"] = inbox.wait_for(20)
    finally:
        imu.close()
        imu.ser.close()
    return seen


def test_witmotion_package_reads_and_configures_the_emulated_imu(monkeypatch: pytest.MonkeyPatch) -> None:
    # witmotion.IMU.__init__ starts its reader thread before it sets self.subscribers: a frame read in between
    # (the emulator streams at once, so the pty holds frames when the port opens) kills that thread with an
    # AttributeError, and the client then hears nothing. A class-level empty table covers the gap (frames before
    # subscribe() go to no one, as they would anyway).
    monkeypatch.setattr(witmotion.IMU, "subscribers", defaultdict(list), raising=False)
    cfg = load_config(CONFIG)
    world = World(cfg)
    imu_cfg = cfg.devices.imus[0]  # type: ignore[union-attr]
    device = make_imu(imu_cfg, world, ImuNoise.none())

    async def main() -> dict[str, Any]:
        service = await serve_on_pty(wit_on_pty(device, world, imu_cfg.disk), imu_cfg.baud)
        try:
            return await asyncio.wait_for(asyncio.to_thread(_session, service.slave_path, imu_cfg.baud), 60.0)
        finally:
            await service.stop()

    seen = asyncio.run(main())
    kinds = {type(m) for m in seen["first"]}
    p = witmotion.protocol
    assert {p.AccelerationMessage, p.AngularVelocityMessage, p.AngleMessage, p.QuaternionMessage} <= kinds
    roll, pitch, _ = seen["angle"]
    assert abs(roll) < 0.01 and abs(pitch) < 0.01  # hanging straight, level hover: the IMU reads level
    assert seen["quaternion"][0] == pytest.approx(1.0, abs=1e-3)
    assert device.rate_hz == 50.0 and device.frame_types() == [witmotion.protocol.AngleMessage.code]
    assert {type(m) for m in seen["after"]} == {p.AngleMessage}
    assert device.saved[0x03] == device.registers[0x03]  # saved
