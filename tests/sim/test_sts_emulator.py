"""The STS servo bus emulator through a memory link, driven from the host end with real bytes on virtual time."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from aet_rt.runtime import run_virtual
from aet_rt.sim.servo_bus.emulator import StsBusEmulator
from aet_rt.sim.servo_bus.memory import ServoMemory
from aet_rt.sim.servo_bus.motor import ServoMotor
from aet_rt.sim.servo_bus.servo import ServoEmulator, eeprom_path, power_on_overrides
from aet_rt.transport import MemoryLink
from protocols.sts import (
    BROADCAST_ID,
    RAD_PER_STEP,
    BusParser,
    StatusPacket,
    action,
    decode_registers,
    decode_registers_raw,
    ping,
    read,
    reg_write,
    sync_read,
    sync_write,
    wire,
    write,
)

BAUD = 1_000_000
BYTE_S = 10 / BAUD


@dataclass
class Rig:
    link: MemoryLink
    bus: StsBusEmulator
    servos: list[ServoEmulator]

    def servo(self, servo_id: int) -> ServoEmulator:
        return self.bus.servo(servo_id)

    async def transact(self, frame: bytes, listen_s: float = 0.01) -> list[tuple[float, bytes]]:
        """Write ``frame``; every chunk the host receives within ``listen_s``, with its time after the write."""
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        self.link.host.write(frame)
        got: list[tuple[float, bytes]] = []
        deadline = t0 + listen_s
        while True:
            try:
                data = await asyncio.wait_for(self.link.host.read(), max(0.0, deadline - loop.time()))
            except TimeoutError:
                return got
            got.append((loop.time() - t0, data))

    async def replies(self, frame: bytes, listen_s: float = 0.01) -> list[StatusPacket]:
        parser = BusParser()
        out: list[StatusPacket] = []
        for _, data in await self.transact(frame, listen_s):
            out += parser.feed(data)
        return out


@asynccontextmanager
async def servo_bus(
    ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6),
    *,
    return_delay: int = 0,
    mode: int = 0,
    eeprom_dir: Path | None = None,
    name: str = "sts_test",
) -> AsyncIterator[Rig]:
    link = MemoryLink(name, BAUD, half_duplex=True)
    servos = [
        ServoEmulator(
            ServoMotor(), ServoMemory.open(eeprom_path(eeprom_dir, i), power_on_overrides(i, return_delay, mode, True))
        )
        for i in ids
    ]
    bus = StsBusEmulator(link.device, servos)
    await link.open()
    task = asyncio.create_task(bus.serve())
    try:
        yield Rig(link, bus, servos)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await link.close()


# -- reference vectors (PROTOCOLS.md §1) -----------------------------------------------------------------------


def _h(text: str) -> bytes:
    return bytes.fromhex(text)


def test_ping_and_read_reference_vectors() -> None:
    async def main() -> None:
        async with servo_bus() as rig:
            rig.servo(1).motor.state.position_steps = 1234.0
            (pong,) = await rig.replies(_h("FF FF 01 02 01 FB"))
            assert (pong.servo_id, int(pong.error), pong.data) == (1, 0, b"")
            (reply,) = await rig.replies(_h("FF FF 01 04 02 38 02 BE"))
            assert reply.servo_id == 1 and decode_registers_raw(56, reply.data) == {"present_position": 1234}

    run_virtual(main())


def test_write_reference_vectors_land_in_memory_and_motor() -> None:
    async def main() -> None:
        async with servo_bus() as rig:
            (ack,) = await rig.replies(_h("FF FF 01 05 03 2A 00 08 C4"))
            assert ack.data == b"" and rig.servo(1).memory.get("goal_position") == 2048
            await rig.replies(_h("FF FF 01 05 03 2A 64 80 E8"))
            s1 = rig.servo(1)
            assert s1.memory.get("goal_position") == -100 and s1.motor.regs.goal_position == -100
            (back,) = await rig.replies(read(1, 42, 2))
            assert back.data == _h("64 80")

    run_virtual(main())


def test_sync_write_reference_vectors() -> None:
    async def main() -> None:
        async with servo_bus() as rig:
            frame = _h("FF FF FE 16 83 2A 02 01 00 08 02 00 04 03 00 0C 04 00 00 05 FF 0F 06 D0 07 2A")
            assert await rig.transact(frame) == []  # broadcast: no reply
            goals = [rig.servo(i).motor.regs.goal_position for i in range(1, 7)]
            assert goals == [2048, 1024, 3072, 0, 4095, 2000]
            frame = _h(
                "FF FF FE 20 83 2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 E8 03"
                " 03 00 08 00 00 E8 03 04 00 08 00 00 E8 03 58"
            )
            assert await rig.transact(frame) == []
            for i in range(1, 5):
                mem = rig.servo(i).memory
                assert (mem.get("goal_position"), mem.get("goal_time"), mem.get("goal_speed")) == (2048, 0, 1000)
                assert rig.servo(i).motor.regs.goal_speed == 1000  # phase bit 2: 1 step/s per LSB
            assert rig.servo(5).memory.get("goal_speed") == 0

    run_virtual(main())


def test_sync_read_reference_vector_replies_in_request_order_with_manual_values() -> None:
    async def main() -> None:
        async with servo_bus() as rig:
            for sid, pos, volts, temp in ((1, 2048, 12.1, 30.0), (2, 2047, 11.9, 35.0)):
                st = rig.servo(sid).motor.state
                st.position_steps, st.voltage_v, st.temperature_c = float(pos), volts, temp
            got = await rig.transact(_h("FF FF FE 06 82 38 08 01 02 36"))
            parser = BusParser()
            packets = [p for _, d in got for p in parser.feed(d)]
            assert [p.servo_id for p in packets] == [1, 2]
            values = [decode_registers(56, p.data) for p in packets]
            assert [v["present_position"] for v in values] == pytest.approx([2048 * RAD_PER_STEP, 2047 * RAD_PER_STEP])
            assert [v["present_voltage"] for v in values] == pytest.approx([12.1, 11.9])
            assert [v["present_temperature"] for v in values] == [30.0, 35.0]
            # each reply after the previous one: request 10 B, then 14 B per reply at 10 µs/byte
            assert [round(t * 1e6, 3) for t, _ in got] == [240.0, 380.0]

    run_virtual(main())


def test_sync_read_order_follows_the_request_not_the_ids() -> None:
    async def main() -> None:
        async with servo_bus(return_delay=10) as rig:
            got = await rig.transact(sync_read(56, 6, [5, 2, 6, 1]))
            parser = BusParser()
            packets = [p for _, d in got for p in parser.feed(d)]
            assert [p.servo_id for p in packets] == [5, 2, 6, 1]
            request = wire.sync_read_request_size(4) * BYTE_S
            reply = wire.status_size(6) * BYTE_S
            expected = [request + k * (reply + 20e-6) + 20e-6 + reply for k in range(4)]
            assert [t for t, _ in got] == pytest.approx(expected, abs=1e-9)

    run_virtual(main())


def test_reset_turns_and_offset_calibration() -> None:
    async def main() -> None:
        async with servo_bus() as rig:
            s1 = rig.servo(1)
            s1.motor.state.position_steps = 2048.0 + 3 * 4096 + 100
            (ack,) = await rig.replies(_h("FF FF 01 04 0B 00 04 EB"))  # OFFSET CAL to 1024
            assert ack.servo_id == 1
            (r,) = await rig.replies(read(1, 56, 2))
            assert decode_registers_raw(56, r.data)["present_position"] == 1024
            s1.motor.state.position_steps += 2 * 4096 + 5  # two more turns and a bit
            await rig.replies(_h("FF FF 01 02 0A F2"))  # RESET id1
            (r,) = await rig.replies(read(1, 56, 2))
            assert decode_registers_raw(56, r.data)["present_position"] == 1029

    run_virtual(main())


# -- timing, status level, broadcast -------------------------------------------------------------------------


@pytest.mark.parametrize("delay_register", [0, 250])
def test_reply_time_is_return_delay_plus_wire_time(delay_register: int) -> None:
    async def main() -> None:
        async with servo_bus(return_delay=delay_register) as rig:
            frame = read(3, 56, 8)
            ((t, data),) = await rig.transact(frame)
            assert len(data) == wire.status_size(8)
            expected = len(frame) * BYTE_S + delay_register * 2e-6 + len(data) * BYTE_S
            assert t == pytest.approx(expected, abs=1e-9)

    run_virtual(main())


def test_status_return_level_zero_answers_only_read_and_ping() -> None:
    async def main() -> None:
        async with servo_bus() as rig:
            assert len(await rig.replies(write(2, 46, b"\x10\x00"))) == 1
            await rig.replies(write(2, 8, b"\x00"))
            assert await rig.transact(write(2, 46, b"\x20\x00")) == []
            assert rig.servo(2).memory.get("goal_speed") == 0x20  # acted on, silently
            assert len(await rig.replies(ping(2))) == 1
            assert len(await rig.replies(read(2, 46, 2))) == 1
            assert await rig.transact(reg_write(2, 46, b"\x30\x00")) == []

    run_virtual(main())


def test_broadcast_write_acts_on_all_and_answers_none_but_ping_does() -> None:
    async def main() -> None:
        async with servo_bus() as rig:
            assert await rig.transact(write(BROADCAST_ID, 41, b"\x05")) == []
            assert {s.motor.regs.acceleration for s in rig.servos} == {5}
        async with servo_bus(ids=(7,), name="sts_single") as rig:
            (pong,) = await rig.replies(ping(BROADCAST_ID))
            assert pong.servo_id == 7

    run_virtual(main())


def test_reg_write_waits_for_action() -> None:
    async def main() -> None:
        async with servo_bus() as rig:
            await rig.replies(reg_write(4, 42, b"\x00\x04"))
            s4 = rig.servo(4)
            assert s4.motor.regs.goal_position != 1024 and s4.memory.get("async_write_flag") == 1
            assert await rig.transact(action()) == []
            assert s4.motor.regs.goal_position == 1024 and s4.memory.get("async_write_flag") == 0

    run_virtual(main())


def test_full_500hz_cycle_takes_the_documented_wire_time() -> None:
    """PROTOCOLS.md §1: 2-byte SYNC_WRITE + L=8 SYNC_READ for six servos is 124 B = 1.24 ms at 1 Mbps (delay 0)."""

    async def main() -> None:
        async with servo_bus() as rig:
            speeds = {i: (100 * i).to_bytes(2, "little") for i in range(1, 7)}
            rig.link.host.write(sync_write(46, 2, speeds))  # queued on the wire before the read
            got = await rig.transact(sync_read(56, 8, list(range(1, 7))))
            assert [rig.servo(i).motor.regs.goal_speed for i in range(1, 7)] == [100 * i for i in range(1, 7)]
            assert got[-1][0] == pytest.approx(1.24e-3, abs=1e-9)

    run_virtual(main())
