"""STS emulator: EEPROM/Lock semantics and persistence, restart, wrong baud, protection ERR bits, fault knobs."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest
from test_sts_emulator import BAUD, servo_bus

from aet_rt.runtime import run_virtual
from aet_rt.sim.servo_bus.motor import STALL_TORQUE_NM, ServoFault
from aet_rt.sim.servo_bus.servo import RESTART_OFFLINE_S
from aet_rt.sim.uart import resample
from protocols.sts import BusParser, ServoError, backup, ping, read, recovery, restart, write, write_register
from tests.golden.seeded import assert_stored


def test_eeprom_write_with_lock_set_is_live_but_lost_on_restart() -> None:
    async def main() -> None:
        async with servo_bus(ids=(1,)) as rig:
            s1 = rig.servo(1)
            assert s1.memory.get("lock") == 1
            await rig.replies(write(1, 13, b"\x3c"))  # max temperature 60 °C, locked
            assert s1.memory.get("max_temperature") == 60 and s1.motor.regs.max_temperature_c == 60
            await rig.transact(restart(1), RESTART_OFFLINE_S + 0.1)
            assert s1.memory.get("max_temperature") == 70

    run_virtual(main())


def test_eeprom_write_with_lock_clear_persists_to_file_and_survives_restart(tmp_path: Path) -> None:
    async def main() -> None:
        async with servo_bus(ids=(1, 2), eeprom_dir=tmp_path) as rig:
            await rig.replies(write_register(1, "lock", 0))
            await rig.replies(write(1, 5, b"\x09"))  # new ID 9, unlocked: saved
            await rig.replies(write_register(9, "lock", 1))
            await rig.transact(restart(9), RESTART_OFFLINE_S + 0.1)
            assert [p.servo_id for p in await rig.replies(ping(9))] == [9]
            assert await rig.replies(ping(1)) == []
        doc = json.loads((tmp_path / "servo_1.json").read_text())
        assert doc["registers"]["id"] == 9
        assert not (tmp_path / "servo_2.json").exists()  # nothing persisted for servo 2
        async with servo_bus(ids=(1,), eeprom_dir=tmp_path, name="sts_reload") as rig:
            assert [p.servo_id for p in await rig.replies(ping(9))] == [9]  # configured id 1 overridden by file

    run_virtual(main())


def test_restart_is_silent_offline_then_back_with_ram_reset() -> None:
    async def main() -> None:
        async with servo_bus(ids=(1, 2)) as rig:
            await rig.replies(write_register(1, "goal_speed", 0.5))
            assert rig.servo(1).memory.get("goal_speed") != 0
            assert await rig.transact(restart(1), 0.5) == []
            assert await rig.replies(ping(1)) == []  # still inside the ~1.8 s window
            assert len(await rig.replies(ping(2))) == 1  # the others are unaffected
            await rig.transact(b"", RESTART_OFFLINE_S - 0.5)
            assert [p.servo_id for p in await rig.replies(ping(1))] == [1]
            assert rig.servo(1).memory.get("goal_speed") == 0

    run_virtual(main())


def test_wrong_baud_register_makes_the_bus_garbage() -> None:
    async def main() -> None:
        async with servo_bus(ids=(1, 2)) as rig:
            await rig.replies(write_register(2, "lock", 0))
            (ack,) = await rig.replies(write_register(2, "baud_rate", 500_000))  # acknowledged at the old rate
            assert ack.servo_id == 2 and rig.servo(2).baud == 500_000
            assert await rig.replies(ping(2)) == []  # it hears garbage, answers nothing valid
            assert [p.servo_id for p in await rig.replies(ping(1))] == [1]  # the 1 Mbps servo is fine
            assert rig.bus._parsers[500_000].counters.frames == 0

    run_virtual(main())


def test_uart_resampling_is_identity_at_equal_rates_and_garbage_otherwise() -> None:
    frame = ping(1)
    assert resample(frame, BAUD, BAUD) == frame
    slow = resample(frame, BAUD, BAUD // 2)
    fast = resample(frame, BAUD // 2, BAUD)
    assert slow != frame and fast != frame
    assert resample(frame, BAUD, BAUD // 2) == slow  # deterministic
    assert BusParser().feed(fast) == [] and BusParser().feed(slow) == []
    # a receiver at twice the rate sees each bit twice: 0x00 at half speed starts with a 0x00 byte it can read
    assert resample(b"\x00", BAUD // 2, BAUD)[0] == 0x00


def test_overload_sets_err_bit_and_shuts_torque_off() -> None:
    async def main() -> None:
        async with servo_bus(ids=(1,)) as rig:
            s1 = rig.servo(1)
            motor = s1.motor
            await rig.replies(write_register(1, "goal_position", 3000 * 2 * 3.141592653589793 / 4096))
            for _ in range(400):  # 0.4 s against a tendon load above the overload threshold (80 %)
                motor.step(0.001, 0.95 * STALL_TORQUE_NM)
            (status,) = await rig.replies(read(1, 65, 1))
            assert status.error & ServoError.OVERLOAD and status.data[0] & ServoFault.OVERLOAD
            before = motor.state.position_steps
            for _ in range(100):
                motor.step(0.001, 0.0)
            assert motor.state.position_steps == pytest.approx(before)  # torque off: no drive towards the goal
            await rig.replies(write_register(1, "torque_enable", 1))  # re-enabling clears the latch
            (status,) = await rig.replies(ping(1))
            assert status.error == ServoError.NONE

    run_virtual(main())


def test_forced_overload_knob() -> None:
    async def main() -> None:
        async with servo_bus(ids=(3,)) as rig:
            rig.servo(3).force_overload()
            (status,) = await rig.replies(ping(3))
            assert status.error == ServoError.OVERLOAD

    run_virtual(main())


def test_fault_knobs_drop_late_corrupt_unplugged() -> None:
    async def main() -> None:
        async with servo_bus(ids=(1, 2)) as rig:
            s1 = rig.servo(1)
            s1.faults.drop_reply_probability = 1.0
            assert await rig.transact(ping(1)) == []
            s1.faults.drop_reply_probability = 0.0
            s1.faults.late_reply_probability, s1.faults.late_reply_s = 1.0, 0.003
            ((t, _),) = await rig.transact(ping(1))
            assert t == pytest.approx(0.003 + 12 * 10e-6, abs=1e-9)
            s1.faults.late_reply_probability = 0.0
            s1.faults.corrupt_reply_probability = 1.0
            parser = BusParser()
            for _, data in await rig.transact(read(1, 56, 8)):
                parser.feed(data)
            assert parser.counters.frames == 0 and parser.counters.checksum_errors + parser.counters.bytes_skipped > 0
            s1.faults.corrupt_reply_probability = 0.0
            s1.faults.unplugged = True
            assert await rig.transact(ping(1)) == []
            assert await rig.transact(write_register(1, "goal_speed", 1.0)) == []
            assert s1.memory.get("goal_speed") == 0  # an unplugged servo does not act either
            assert len(await rig.replies(ping(2))) == 1

    run_virtual(main())


def test_drop_probability_is_seeded() -> None:
    async def run() -> list[int]:
        async with servo_bus(ids=(1,)) as rig:
            rig.servo(1).faults.drop_reply_probability = 0.5
            return [len(await rig.replies(ping(1))) for _ in range(40)]

    a, b = run_virtual(run()), run_virtual(run())
    assert a == b and 5 < sum(a) < 35
    assert_stored("sim.sts.dropped_replies", a)


def test_backup_keeps_locked_writes_and_recovery_restores_factory() -> None:
    async def main() -> None:
        async with servo_bus(ids=(4,), return_delay=0) as rig:
            s4 = rig.servo(4)
            await rig.replies(write_register(4, "max_temperature", 60.0))  # locked: live only
            await rig.replies(backup(4))
            await rig.transact(restart(4), RESTART_OFFLINE_S + 0.1)
            assert s4.memory.get("max_temperature") == 60  # BACKUP saved it
            await rig.replies(recovery(4))
            assert s4.servo_id == 1 and s4.memory.get("return_delay") == 250 and s4.memory.get("max_temperature") == 70
            assert [p.servo_id for p in await rig.replies(ping(1), 0.02)] == [1]  # now answers as ID 1, 500 µs late

    run_virtual(main())


def test_garbage_and_hostile_writes_do_not_break_the_bus() -> None:
    rng = random.Random(7)

    async def main() -> None:
        async with servo_bus(ids=(1, 2)) as rig:
            await rig.replies(write_register(2, "lock", 0))
            await rig.transact(write(2, 6, b"\x09"))  # baud code 9: not in the table
            for _ in range(200):
                junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
                rig.link.host.write(junk)
            for address in (0, 40, 56, 86, 200, 255):  # reads anywhere, RO writes, out-of-table writes
                rig.link.host.write(read(1, address, 1))
                rig.link.host.write(write(1, address, b"\x01"))
            await rig.transact(b"", 0.05)
            assert [p.servo_id for p in await rig.replies(ping(1))] == [1]
            assert rig.servo(1).memory.get("firmware_major") == 3  # read-only registers kept

    run_virtual(main())
