"""Feetech's SDK (``scservo_sdk``) on a pty served by the bus emulator, for what the basic SDK conformance test
(tests/sim/test_conformance_sdk.py) does not exercise: REG_WRITE + broadcast ACTION, broadcast WRITE (no reply),
4-byte reads, multi-byte writes read back as the SDK packs them, a GroupSyncRead with one servo unplugged, and a
ping of an absent ID.

Real pty, no echo (the SDK does not strip echoes); the SDK's packet timeout widened so a loaded machine cannot
fail the test; no timing asserts.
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
from tests.external import require_module

scs = require_module("scservo_sdk")
scs_def = require_module("scservo_sdk.scservo_def")
scs_port = require_module("scservo_sdk.port_handler")

IDS = (1, 2, 3)
GOAL_POSITION, GOAL_SPEED, ACCELERATION, MIN_ANGLE, PRESENT_POSITION, MODEL = 42, 46, 41, 9, 56, 3
BROADCAST = 0xFE


@pytest.fixture
def sdk(monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    monkeypatch.setattr(scs_port, "LATENCY_TIMER", 250)
    previous = scs_def.SCS_GETEND()
    try:
        yield scs.PacketHandler(0)
    finally:
        scs_def.SCS_SETEND(previous)


def _servos() -> list[ServoEmulator]:
    out = []
    for i in IDS:
        motor = ServoMotor()
        motor.state.position_steps = 1000.0 * i
        out.append(ServoEmulator(motor, ServoMemory.open(None, power_on_overrides(i, 0, 0, True))))
    return out


def _session(ph: Any, path: str, servos: list[ServoEmulator]) -> dict[str, Any]:
    port = scs.PortHandler(path)
    assert port.openPort()
    seen: dict[str, Any] = {}
    try:
        seen["absent"] = ph.ping(port, 9)
        seen["model"] = ph.read2ByteTxRx(port, 2, MODEL)
        seen["angle_limits"] = ph.read4ByteTxRx(port, 1, MIN_ANGLE)
        seen["angle_bytes"] = ph.readTxRx(port, 1, MIN_ANGLE, 4)
        seen["reg_write"] = [ph.regWriteTxRx(port, i, GOAL_SPEED, 2, [0x20 * i, 0x01]) for i in IDS]
        seen["speed_before_action"] = [ph.read2ByteTxRx(port, i, GOAL_SPEED)[0] for i in IDS]
        seen["action"] = ph.action(port, BROADCAST)
        seen["speed_after_action"] = [ph.read2ByteTxRx(port, i, GOAL_SPEED)[0] for i in IDS]
        seen["broadcast_write"] = ph.write1ByteTxOnly(port, BROADCAST, ACCELERATION, 77)
        seen["acceleration"] = [ph.read1ByteTxRx(port, i, ACCELERATION)[0] for i in IDS]
        seen["write4"] = ph.write4ByteTxRx(port, 3, GOAL_POSITION, 0x0123_0456)
        seen["read4"] = ph.read4ByteTxRx(port, 3, GOAL_POSITION)
        servos[1].faults.unplugged = True
        reader = scs.GroupSyncRead(port, ph, PRESENT_POSITION, 2)
        for i in IDS:
            reader.addParam(i)
        seen["sync_read_one_missing"] = reader.txRxPacket()
        seen["sync_available"] = {i: reader.isAvailable(i, PRESENT_POSITION, 2) for i in IDS}
        seen["sync_position_1"] = reader.getData(1, PRESENT_POSITION, 2)
    finally:
        port.closePort()
    return seen


def test_feetech_sdk_broadcast_reg_write_and_missing_servo(sdk: Any) -> None:
    servos = _servos()

    async def main() -> dict[str, Any]:
        service = await serve_on_pty(sts_on_pty(servos), 1_000_000)
        try:
            return await asyncio.wait_for(asyncio.to_thread(_session, sdk, service.slave_path, servos), 60.0)
        finally:
            await service.stop()

    seen = asyncio.run(main())
    ok = scs_def.COMM_SUCCESS
    assert seen["absent"][1] == scs_def.COMM_RX_TIMEOUT
    assert seen["model"] == (521, ok, 0)
    data, result, _ = seen["angle_bytes"]
    assert result == ok and seen["angle_limits"][1] == ok
    assert seen["angle_limits"][0] == scs.SCS_MAKEDWORD(scs.SCS_MAKEWORD(data[0], data[1]),
                                                        scs.SCS_MAKEWORD(data[2], data[3]))  # fmt: skip
    assert seen["reg_write"] == [(ok, 0)] * len(IDS)
    assert seen["speed_before_action"] == [0, 0, 0]  # registered, not yet applied
    assert seen["action"] == ok
    assert seen["speed_after_action"] == [0x20 * i + 0x100 for i in IDS]
    assert seen["broadcast_write"] == ok and seen["acceleration"] == [77, 77, 77]
    assert seen["write4"] == (ok, 0) and seen["read4"] == (0x0123_0456, ok, 0)
    assert servos[2].motor.regs.goal_position == 0x0456
    # the SDK's GroupSyncRead gives up at the first missing reply; the replies before it are kept
    assert seen["sync_read_one_missing"] == scs_def.COMM_RX_TIMEOUT
    assert seen["sync_available"][1] and not seen["sync_available"][2]
    assert seen["sync_position_1"] == round(servos[0].motor.state.position_steps)
