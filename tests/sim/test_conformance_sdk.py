"""Conformance: Feetech's own SDK (``scservo_sdk``) drives the emulated bus through a real pty at 1 Mbps.

The SDK opens the /dev/pts path with its PortHandler (pyserial) and runs its blocking, busy-polling transactions
in a worker thread while the emulator serves the pty master on the event loop. Real time and a real pty: no
timing asserts; the SDK's packet timeout is widened (its 16 ms latency-timer constant) so a loaded machine
cannot fail the test. The SDK does not strip echoes, so the bus is served without echo (as on an adapter that
does not loop back).
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from typing import Any

import pytest

from aet_rt.sim.backend import serve_on_pty, sts_on_pty
from aet_rt.sim.servo_bus.memory import ServoMemory
from aet_rt.sim.servo_bus.motor import ServoMotor
from aet_rt.sim.servo_bus.servo import ServoEmulator, power_on_overrides
from protocols.sts import decode_sign_magnitude
from tests.external import require_module

scs = require_module("scservo_sdk")
scs_def = require_module("scservo_sdk.scservo_def")
scs_port = require_module("scservo_sdk.port_handler")

IDS = (1, 2, 3, 4, 5, 6)


@pytest.fixture
def sdk(monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    monkeypatch.setattr(scs_port, "LATENCY_TIMER", 250)  # packet timeout 2·250 + 2 ms instead of 34 ms
    previous = scs_def.SCS_GETEND()
    try:
        yield scs.PacketHandler(0)  # STS: little-endian (a module global of the SDK)
    finally:
        scs_def.SCS_SETEND(previous)


def _servos() -> list[ServoEmulator]:
    out = []
    for i in IDS:
        motor = ServoMotor()
        motor.state.position_steps = 2000.0 + 10 * i
        motor.state.speed_steps_s = -5.0 * i
        motor.state.load_permille = 12.0 * i
        out.append(ServoEmulator(motor, ServoMemory.open(None, power_on_overrides(i, 0, 0, True))))
    return out


def _session(ph: Any, path: str) -> dict[str, Any]:
    """Everything the SDK does, in its own thread; returns what it saw."""
    port = scs.PortHandler(path)
    assert port.openPort()
    seen: dict[str, Any] = {}
    try:
        seen["ping"] = {i: ph.ping(port, i) for i in IDS}
        seen["write"] = ph.write2ByteTxRx(port, 1, 42, 3000)
        seen["read"] = ph.read2ByteTxRx(port, 1, 42)
        writer = scs.GroupSyncWrite(port, ph, 46, 2)
        for i in IDS:
            speed = 100 * i
            assert writer.addParam(i, [speed & 0xFF, speed >> 8])
        seen["sync_write"] = writer.txPacket()
        reader = scs.GroupSyncRead(port, ph, 56, 6)
        for i in IDS:
            assert reader.addParam(i)
        seen["sync_read"] = reader.txRxPacket()
        seen["values"] = {
            i: tuple(reader.getData(i, a, 2) for a in (56, 58, 60)) if reader.isAvailable(i, 56, 6) else None
            for i in IDS
        }
    finally:
        port.closePort()
    return seen


def test_feetech_sdk_on_a_pty(sdk: Any) -> None:
    servos = _servos()

    async def main() -> dict[str, Any]:
        service = await serve_on_pty(sts_on_pty(servos), 1_000_000)
        try:
            return await asyncio.wait_for(asyncio.to_thread(_session, sdk, service.slave_path), 60.0)
        finally:
            await service.stop()

    seen = asyncio.run(main())
    ok = scs_def.COMM_SUCCESS
    assert seen["ping"] == {i: (521, ok, 0) for i in IDS}  # model number 521 (STS3032)
    assert seen["write"] == (ok, 0)
    assert seen["read"] == (3000, ok, 0)
    assert servos[0].motor.regs.goal_position == 3000
    assert seen["sync_write"] == ok
    assert [s.motor.regs.goal_speed for s in servos] == [100 * i for i in IDS]
    assert seen["sync_read"] == ok
    for i, s in zip(IDS, servos, strict=True):
        position, speed, load = seen["values"][i]
        assert position == round(s.motor.state.position_steps)
        assert decode_sign_magnitude(speed, 15) == -5 * i
        assert decode_sign_magnitude(load, 10) == 12 * i
