"""ServoBus on a scripted one-wire bus, virtual time: the cycle, per-servo faults, echo, configuration, link loss."""

from __future__ import annotations

import asyncio
import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from aet_rt.devices.errors import DriverArgumentError
from aet_rt.devices.servo_bus import ReelGeometry, ServoBus, Submit
from aet_rt.runtime import run_virtual
from aet_rt.state import DeviceState, Fields
from protocols.sts import Instruction

from .scripted import Fault, LinkWithout, ServoRig, servo_bus_config

STEP = 2 * math.pi / 4096


def _present(rig: ServoRig) -> None:
    for sid, servo in rig.servos.items():
        servo.set_present(position=100 * sid, speed=-10 * sid, load=-50 * sid, voltage_dv=60 + sid, temp_c=30 + sid)


def test_cycle_happy_path_lands_in_state_in_si_units() -> None:
    async def main() -> None:
        reel = ReelGeometry(radius_m=0.01, zero_steps={f"s{k // 2 + 1}_{'rp'[k % 2]}": 0 for k in range(6)})
        async with ServoRig(reel=reel) as rig:
            assert all(r.state is DeviceState.OK for r in rig.setup)  # type: ignore[attr-defined]
            _present(rig)
            rig.start()
            await rig.cycles(3, speeds=(1.0, -1.0, 0.5, 0.0, 2.0, -2.0))
            snap = rig.store.snapshot()
            for k in range(6):
                sid = k + 1
                fb = snap.servos[k].value
                assert not fb.stale and snap.servos[k].valid
                assert fb.position_rad == pytest.approx(100 * sid * STEP)
                assert fb.speed_rad_s == pytest.approx(-10 * sid * STEP)
                assert fb.load_fraction == pytest.approx(-0.05 * sid)
                assert fb.voltage_v == pytest.approx(6.0 + 0.1 * sid)
                assert fb.temperature_c == pytest.approx(30 + sid)
            d = snap.motor_displacement.value
            np.testing.assert_allclose(d.d_m, [0.01 * 100 * sid * STEP for sid in range(1, 7)])
            np.testing.assert_allclose(d.rate_m_s, [0.01 * -10 * sid * STEP for sid in range(1, 7)])
            # goal speeds reached the servos in steps/s (speed unit 1 step/s), sign-magnitude at bit 15
            for k, w in enumerate((1.0, -1.0, 0.5, 0.0, 2.0, -2.0)):
                assert rig.servos[k + 1].word(46, 15) == round(w / STEP)
            assert rig.bus.cycles == 3
            assert rig.bus.health().state is DeviceState.OK

    run_virtual(main())


def test_direction_and_order_follow_the_motor_frame() -> None:
    cfg = servo_bus_config()
    servos = [s.model_copy(update={"direction": -1}) if s.id == 2 else s for s in cfg.servos]
    # bus order differs from motor order: s2_r listed first
    servos = [servos[2], servos[0], servos[1], servos[3], servos[4], servos[5]]
    cfg = cfg.model_copy(update={"servos": tuple(servos)})

    async def main() -> None:
        async with ServoRig(cfg) as rig:
            for sid, servo in rig.servos.items():
                servo.set_present(position=1000 + sid)
            rig.start()
            await rig.cycles(1)
            for servo in rig.servos.values():
                servo.set_present(position=1000 + servo.servo_id + 10 * servo.servo_id)
            await rig.cycles(1, speeds=(0.0, 1.0, 0.0, 0.0, 0.0, 0.0))
            snap = rig.store.snapshot()
            assert rig.bus.motor_names == ("s1_r", "s1_p", "s2_r", "s2_p", "s3_r", "s3_p")
            expected = [0.01 * 10 * sid * STEP for sid in range(1, 7)]
            expected[1] *= -1  # servo 2 turns the other way
            np.testing.assert_allclose(snap.motor_displacement.value.d_m, expected)
            assert snap.servos[0].value.position_rad == pytest.approx((1000 + 3 + 30) * STEP)  # bus position 0 = id 3
            assert rig.servos[2].word(46, 15) == -round(1.0 / STEP)

    run_virtual(main())


@pytest.mark.parametrize(
    ("fault", "counter"),
    [
        (Fault(drop=True, times=1, only=Instruction.SYNC_READ), "missing"),
        (Fault(corrupt=True, times=1, only=Instruction.SYNC_READ), "corrupt"),
        (Fault(length_delta=-1, times=1, only=Instruction.SYNC_READ), "wrong_length"),
        (Fault(length_delta=2, times=1, only=Instruction.SYNC_READ), "wrong_length"),
    ],
)
@pytest.mark.parametrize("victim", [1, 3, 6])
def test_one_bad_reply_degrades_only_that_servo_in_the_same_cycle(fault: Fault, counter: str, victim: int) -> None:
    async def main() -> None:
        async with ServoRig() as rig:
            _present(rig)
            rig.start()
            await rig.cycles(2)
            before = rig.store.snapshot()
            for servo in rig.servos.values():
                servo.set_present(position=100 * servo.servo_id + 10)
            rig.fake.faults[victim] = dataclasses.replace(fault)  # fresh: the knob counts down
            await rig.cycles(1)
            snap = rig.store.snapshot()
            for k in range(6):
                sid = k + 1
                field = snap.servos[k]
                if sid == victim:
                    assert field.value.stale
                    assert field.stamp == before.servos[k].stamp  # held at its last good reading
                    assert field.value.position_rad == pytest.approx(100 * sid * STEP)
                    assert rig.bus.servo_health(k).counters[counter] == 1
                    assert rig.bus.servo_health(k).state is DeviceState.DEGRADED
                else:
                    assert not field.value.stale
                    assert field.stamp > before.servos[k].stamp
                    assert field.value.position_rad == pytest.approx((100 * sid + 10) * STEP)
                    assert counter not in rig.bus.servo_health(k).counters
            await rig.cycles(1)  # the next cycle brings it back
            assert not rig.store.snapshot().servos[victim - 1].value.stale

    run_virtual(main())


@pytest.mark.parametrize("extra_s", [0.0005, 0.0012, 0.0016])
def test_late_reply_is_not_taken_for_a_later_cycle(extra_s: float) -> None:
    """Servo 4's reply of cycle n arrives after its timeout: still in cycle n, while cycle n+1's request is on
    the wire, or inside cycle n+1 before servo 4 could have answered it. Servo 4 is silent in cycle n+1: it must
    stay stale with its old value, the late reply counted. (A reply delayed by a whole cycle into the very slot
    of the same servo cannot be told apart: STS replies carry no sequence number.)"""

    async def main() -> None:
        async with ServoRig() as rig:
            _present(rig)
            rig.start()
            await rig.cycles(1)
            rig.servos[4].set_present(position=410)
            rig.fake.faults[4] = Fault(delay_s=extra_s, times=1, only=Instruction.SYNC_READ)
            await rig.cycles(1)
            assert rig.store.snapshot().servos[3].value.stale
            rig.servos[4].set_present(position=420)
            rig.fake.faults[4] = Fault(drop=True, times=1, only=Instruction.SYNC_READ)
            await rig.cycles(1)
            fb = rig.store.snapshot().servos[3].value
            assert fb.stale and fb.position_rad == pytest.approx(400 * STEP)
            assert rig.bus.health().counters["late"] == 1
            await rig.cycles(1)
            fb = rig.store.snapshot().servos[3].value
            assert not fb.stale and fb.position_rad == pytest.approx(420 * STEP)
            others = [rig.store.snapshot().servos[k].value.stale for k in (0, 1, 2, 4, 5)]
            assert not any(others)

    run_virtual(main())


def test_echo_is_stripped_on_a_one_wire_bus() -> None:
    async def main() -> None:
        async with ServoRig(echo=True) as rig:
            assert all(r.state is DeviceState.OK for r in rig.setup)  # type: ignore[attr-defined]
            _present(rig)
            rig.start()
            await rig.cycles(5)
            snap = rig.store.snapshot()
            assert all(not s.value.stale for s in snap.servos)
            counters = rig.bus.health().counters
            assert counters["echoes"] >= 10 and "echo_mismatch" not in counters
            assert "unexpected" not in counters and "late" not in counters
            assert counters["frames"] >= 30

    run_virtual(main())


def test_speed_write_and_sync_read_leave_in_one_write_per_cycle_and_their_echoes_are_stripped() -> None:
    async def main() -> None:
        async with ServoRig(echo=True) as rig:
            _present(rig)
            rig.start()
            await rig.cycles(2, speeds=(0.5,) * 6)
            writes0 = rig.link.host.counters.chunks_tx
            await rig.cycles(10, speeds=(0.5,) * 6)
            assert rig.link.host.counters.chunks_tx - writes0 == 10  # one syscall per cycle, not two
            assert all(servo.word(46, 15) > 0 for servo in rig.servos.values())  # the speed part reached them
            snap = rig.store.snapshot()
            assert all(not s.value.stale for s in snap.servos)
            counters = rig.bus.health().counters
            assert "echo_mismatch" not in counters and "unexpected" not in counters and "late" not in counters

    run_virtual(main())


def test_unexpected_echo_is_never_taken_for_a_reply() -> None:
    """The adapter echoes but the driver was told it does not: echoed PING/READ frames parse as valid status
    frames from the very servo asked, but arrive too early to be its reply and are refused."""

    async def main() -> None:
        async with ServoRig(echo=True, driver_echo=False) as rig:
            assert all(r.state is DeviceState.OK for r in rig.setup)  # type: ignore[attr-defined]
            assert rig.bus.health().counters["late"] >= 6  # the PING echoes at least
            _present(rig)
            rig.start()
            await rig.cycles(3)
            assert all(not s.value.stale for s in rig.store.snapshot().servos)

    run_virtual(main())


def test_configuration_writes_and_verifies_and_skips_a_dead_servo() -> None:
    async def main() -> None:
        async with ServoRig(dead=(5,)) as rig:
            states = {r.servo_id: r.state for r in rig.setup}  # type: ignore[attr-defined]
            assert states == {
                1: DeviceState.OK,
                2: DeviceState.OK,
                3: DeviceState.OK,
                4: DeviceState.OK,
                5: DeviceState.ABSENT,
                6: DeviceState.OK,
            }
            for servo in rig.servos.values():
                assert servo.mem[7] == 0 and servo.mem[8] == 1 and servo.mem[33] == 1 and servo.mem[40] == 1
                assert servo.word(48) == 800 and servo.word(46, 15) == 0
            _present(rig)
            rig.start()
            await rig.cycles(3)
            snap = rig.store.snapshot()
            assert [not snap.servos[k].valid for k in range(6)] == [False, False, False, False, True, False]
            assert all(not snap.servos[k].value.stale for k in (0, 1, 2, 3, 5))
            assert snap.health["servo_bus/s3_r"].value.state is DeviceState.ABSENT
            assert not snap.motor_displacement.valid  # one motor never read: D is not trusted
            sync_reads = [p for p in rig.fake.requests if p.instruction is Instruction.SYNC_READ]
            assert all(5 not in p.params[2:] for p in sync_reads)

    run_virtual(main())


def test_wrong_model_and_refused_register_fail_that_servo_only() -> None:
    async def main() -> None:
        rig = ServoRig()
        rig.servos[2].mem[3:5] = (777).to_bytes(2, "little")
        rig.servos[3].frozen.add(33)  # refuses the mode write
        async with rig:
            by_id = {r.servo_id: r for r in rig.setup}  # type: ignore[attr-defined]
            assert by_id[2].state is DeviceState.FAILED and "777" in by_id[2].reason
            assert by_id[3].state is DeviceState.FAILED and "mode" in by_id[3].reason
            assert all(by_id[i].state is DeviceState.OK for i in (1, 4, 5, 6))

    run_virtual(main())


@pytest.mark.parametrize(("drops", "max_retries", "ok"), [(1, 1, True), (2, 1, False), (2, 2, True), (1, 0, False)])
def test_configuration_retries_are_bounded(drops: int, max_retries: int, ok: bool) -> None:
    cfg = servo_bus_config(retry={"max_retries": max_retries})

    async def main() -> None:
        rig = ServoRig(cfg, configure=False)
        rig.fake.faults[2] = Fault(drop=True, times=drops, only=Instruction.PING)
        async with rig:
            setup = await rig.bus.configure()
            pings = [p for p in rig.fake.requests if p.instruction is Instruction.PING and p.servo_id == 2]
            assert len(pings) == min(drops + 1, max_retries + 1)
            assert (setup[1].state is DeviceState.OK) is ok

    run_virtual(main())


def test_in_cycle_reread_only_when_the_budget_allows() -> None:
    cfg = servo_bus_config(retry={"max_retries": 1, "max_retries_per_cycle": 1})

    async def main() -> None:
        async with ServoRig(cfg) as rig:
            _present(rig)
            rig.start()
            await rig.cycles(1)
            n_reads = sum(p.instruction is Instruction.READ and p.servo_id == 1 for p in rig.fake.requests)
            rig.fake.faults[1] = Fault(drop=True, times=1, only=Instruction.SYNC_READ)
            await rig.cycles(1)
            assert not rig.store.snapshot().servos[0].value.stale  # re-read with READ saved the cycle
            assert rig.bus.servo_health(0).counters["retries"] == 1
            reads = [p for p in rig.fake.requests if p.instruction is Instruction.READ and p.servo_id == 1]
            assert len(reads) == n_reads + 1
            # the last servo's miss is only known at ~1.7 ms: a re-read would overrun the 2 ms cycle
            rig.fake.faults[6] = Fault(drop=True, times=1, only=Instruction.SYNC_READ)
            await rig.cycles(1)
            assert rig.store.snapshot().servos[5].value.stale
            assert "retries" not in rig.bus.servo_health(5).counters

    run_virtual(main())


def test_submit_cycle_is_non_blocking_and_counts_overruns() -> None:
    async def main() -> None:
        async with ServoRig() as rig:
            rig.start()
            await asyncio.sleep(0)
            with pytest.raises(DriverArgumentError):
                rig.bus.submit_cycle([0.0] * 5)
            assert rig.bus.submit_cycle([math.nan] * 6) is Submit.REJECTED
            assert rig.bus.submit_cycle([0.0] * 6) is Submit.STARTED
            await asyncio.sleep(0.0005)  # the cycle is on the wire
            assert rig.bus.submit_cycle([0.1] * 6) is Submit.OVERRUN
            assert rig.bus.submit_cycle([0.2] * 6) is Submit.OVERRUN  # latest wins
            await asyncio.sleep(0.006)
            assert rig.bus.cycles == 2
            assert rig.servos[1].word(46, 15) == round(0.2 / STEP)
            counters = rig.bus.health().counters
            assert counters["overruns"] == 2 and counters["rejected"] == 1

    run_virtual(main())


def test_link_closed_fails_health_without_raising() -> None:
    async def main() -> None:
        async with ServoRig() as rig:
            _present(rig)
            task = rig.start()
            await rig.cycles(2)
            await rig.link.host.close()
            await rig.cycles(2)
            await asyncio.wait_for(task, 1.0)  # run() returned by itself, no exception
            assert task.exception() is None
            h = rig.store.snapshot().health["servo_bus"].value
            assert h.state is DeviceState.FAILED and "link lost" in (h.last_error or "")
            assert rig.bus.submit_cycle([0.0] * 6) is Submit.OFFLINE

    run_virtual(main())


def test_link_loss_reconnects_with_backoff_and_reconfigures() -> None:
    from aet_rt.transport import MemoryLink

    from .scripted import ScriptedServo, ScriptedServoBus

    async def main() -> None:
        spare = MemoryLink("servo_bus_2", 1_000_000, half_duplex=True)
        await spare.open()
        servos = {i: ScriptedServo(i) for i in range(1, 7)}
        for sid, s in servos.items():
            s.set_present(position=50 * sid)
        fake2 = asyncio.create_task(ScriptedServoBus(spare.device, servos).run())
        attempts = 0

        async def opener() -> object:
            nonlocal attempts
            attempts += 1
            if attempts < 3:
                raise OSError("adapter not back yet")
            return spare.host

        try:
            async with ServoRig(opener=opener) as rig:
                _present(rig)
                rig.start()
                await rig.cycles(2)
                await rig.link.host.close()
                await asyncio.sleep(1.0)
                await rig.cycles(2)
                assert attempts == 3
                snap = rig.store.snapshot()
                assert snap.servos[2].value.position_rad == pytest.approx(150 * STEP)
                assert rig.bus.health().counters["reconnects"] == 1
                assert rig.bus.health().state is DeviceState.OK
        finally:
            fake2.cancel()
            await asyncio.gather(fake2, return_exceptions=True)
            await spare.close()

    run_virtual(main())


def test_safe_stop_zeroes_speeds_and_turns_torque_off() -> None:
    async def main() -> None:
        async with ServoRig() as rig:
            rig.start()
            await rig.cycles(2, speeds=(1.0,) * 6)
            assert all(s.word(46, 15) != 0 for s in rig.servos.values())
            assert await rig.bus.safe_stop(torque_off=True)
            assert all(s.word(46, 15) == 0 and s.mem[40] == 0 for s in rig.servos.values())
            assert rig.bus.submit_cycle([1.0] * 6) is Submit.HALTED

    run_virtual(main())


def test_fields_cover_what_the_driver_publishes() -> None:
    keys = ServoBus.fields(servo_bus_config())
    assert Fields.MOTOR_DISPLACEMENT in keys and Fields.health("servo_bus/s3_p") in keys
    assert len(keys) == 6 + 1 + 6 + 1


def test_status_error_bits_are_data_not_a_miss() -> None:
    async def main() -> None:
        async with ServoRig() as rig:
            _present(rig)
            rig.start()
            rig.fake.faults[2] = Fault(error=0x20, only=Instruction.SYNC_READ)  # overload, every reply
            await rig.cycles(3)
            fb = rig.store.snapshot().servos[1].value
            assert fb.error_flags == 0x20 and not fb.stale
            h = rig.bus.servo_health(1)
            assert h.counters["error_replies"] == 3 and "overload" in (h.last_error or "").lower()
            assert "missing" not in h.counters

    run_virtual(main())


def test_half_duplex_adapter_without_echo_is_learned() -> None:
    """Auto echo: a half-duplex link is first assumed to echo; an adapter that never does is learned quickly
    and the cycle is unaffected either way."""

    async def main() -> None:
        async with ServoRig(echo=False, half_duplex=True) as rig:
            assert not rig.bus.io.echo
            misses = rig.bus.health().counters["echo_mismatch"]
            assert 4 <= misses <= 8
            _present(rig)
            rig.start()
            await rig.cycles(5)
            assert rig.bus.health().counters["echo_mismatch"] == misses
            assert all(not s.value.stale for s in rig.store.snapshot().servos)

    run_virtual(main())


def test_500hz_scheduler_task_drives_the_bus_without_blocking() -> None:
    from aet_rt.runtime import Scheduler, TaskContext, TaskSpec, VirtualClock

    async def main() -> None:
        async with ServoRig() as rig:
            _present(rig)
            results: list[Submit] = []

            def speed_loop(ctx: TaskContext) -> None:
                results.append(rig.bus.submit_cycle([0.5] * 6))

            clock = VirtualClock.current()
            sched = Scheduler([TaskSpec(name="speed", rate_hz=500, budget_us=200, fn=speed_loop)], clock)
            snapshot = await sched.run(duration=0.2, side=[rig.bus.run()])
            assert len(results) == 100 and set(results) == {Submit.STARTED}
            assert rig.bus.cycles >= 99
            assert snapshot.tasks[0].overruns == 0
            assert "overruns" not in rig.bus.health().counters
            snap = rig.store.snapshot()
            assert all(s.is_fresh(clock.now(), 0.004) for s in snap.servos)

    run_virtual(main())


def test_displacement_is_continuous_across_the_register_turn() -> None:
    """A reel in wheel mode reports 0..4095: D must not jump a whole turn at the wrap, even after a gap."""

    async def main() -> None:
        async with ServoRig(reel=ReelGeometry(radius_m=0.01, tare=False)) as rig:
            for servo in rig.servos.values():
                servo.set_present(position=4000, speed=2000)
            rig.start()
            await rig.cycles(1)
            steps = [4000]
            for _ in range(4):  # 4000 → 4040 → 4080 → 24 (wrapped) → …
                rig.servos[1].set_present(position=(steps[-1] + 40) % 4096, speed=2000)
                steps.append(steps[-1] + 40)
                await rig.cycles(1)
            rig.servos[1].set_present(position=(steps[-1] + 40) % 4096, speed=2000)
            await rig.cycles(1)
            d = rig.store.snapshot().motor_displacement.value.d_m[0]
            assert d == pytest.approx(0.01 * (steps[-1] + 40) * STEP)
            # 80 ms without replies at 3000 steps/s: 240 steps pass unseen; the speed says where it is
            rig.fake.faults[1] = Fault(drop=True, only=Instruction.SYNC_READ)
            await rig.cycles(40)
            rig.fake.faults.clear()
            rig.servos[1].set_present(position=(steps[-1] + 40 + 240 + 8) % 4096, speed=3000)
            await rig.cycles(1)
            d = rig.store.snapshot().motor_displacement.value.d_m[0]
            assert d == pytest.approx(0.01 * (steps[-1] + 40 + 240 + 8) * STEP)

    run_virtual(main())


def test_request_queued_before_safe_stop_moves_nothing() -> None:
    async def main() -> None:
        async with ServoRig() as rig:
            rig.start()
            await rig.cycles(1, speeds=(1.0,) * 6)
            rig.bus.submit_cycle([2.0] * 6)
            await asyncio.sleep(0.0003)  # in flight
            rig.bus.submit_cycle([3.0] * 6)  # queued behind it
            assert await rig.bus.safe_stop()
            await asyncio.sleep(0.01)
            assert all(s.word(46, 15) == 0 for s in rig.servos.values())

    run_virtual(main())


def test_run_configures_when_not_configured() -> None:
    async def main() -> None:
        async with ServoRig(configure=False) as rig:
            _present(rig)
            rig.start()
            await asyncio.sleep(0.05)
            await rig.cycles(2)
            assert all(not s.value.stale and s.valid for s in rig.store.snapshot().servos)

    run_virtual(main())


def test_position_mode_servo_gets_its_angle_limits_and_no_goal_speed() -> None:
    cfg = servo_bus_config()
    limits = {"position_min_steps": 100, "position_max_steps": 4000}
    servos = [
        s.model_copy(update={"mode": "position", "limits": s.limits.model_copy(update=limits)}) if s.id == 6 else s
        for s in cfg.servos
    ]
    cfg = cfg.model_copy(update={"servos": tuple(servos)})

    async def main() -> None:
        async with ServoRig(cfg) as rig:
            s6 = rig.servos[6]
            assert s6.mem[33] == 0 and s6.word(9) == 100 and s6.word(11) == 4000
            rig.start()
            await rig.cycles(1, speeds=(1.0,) * 6)
            writes = [p for p in rig.fake.requests if p.instruction is Instruction.SYNC_WRITE]
            ids = writes[-1].params[2::3]
            assert list(ids) == [1, 2, 3, 4, 5]

    run_virtual(main())


def test_speed_is_clamped_and_stops_at_the_position_limit() -> None:
    cfg = servo_bus_config()
    limits = {"position_min_steps": -1000, "position_max_steps": 1000, "speed_max_steps_s": 500}
    servos = [s.model_copy(update={"limits": s.limits.model_copy(update=limits)}) for s in cfg.servos]
    cfg = cfg.model_copy(update={"servos": tuple(servos)})

    async def main() -> None:
        async with ServoRig(cfg, reel=ReelGeometry(tare=False)) as rig:
            for servo in rig.servos.values():
                servo.set_present(position=0)
            rig.servos[2].set_present(position=1000)
            rig.start()
            await rig.cycles(2, speeds=(1.0, 1.0, -1.0, 0.0, 0.0, 0.0))
            assert rig.servos[1].word(46, 15) == 500  # 1 rad/s = 652 steps/s, clamped
            assert rig.servos[2].word(46, 15) == 0  # at its upper limit: no further
            assert rig.servos[3].word(46, 15) == -500
            await rig.cycles(1, speeds=(0.0, -1.0, 0.0, 0.0, 0.0, 0.0))
            assert rig.servos[2].word(46, 15) == -500  # back away from the limit is allowed
            assert rig.bus.servo_health(1).counters["limit_stops"] >= 1

    run_virtual(main())


def test_noisy_bus_soak_never_raises_and_never_accepts_a_wrong_value() -> None:
    """Bit errors, lost chunks and split deliveries on the host side for 1000 cycles: every cycle completes,
    faults are counted per servo, and every value taken is exactly what the servo sent."""

    async def main() -> None:
        async with ServoRig(echo=True) as rig:
            for sid, servo in rig.servos.items():
                servo.set_present(position=1000 + sid, speed=7 * sid, load=-3 * sid)
            rx = rig.link.to_host
            rx.bit_error_rate, rx.drop_probability, rx.chunk_bytes = 3e-4, 0.01, 5
            seen: list[tuple[int, float]] = []
            publish = rig.bus._publisher.publish

            def spy(key: Any, value: Any, stamp: float, valid: bool = True) -> None:
                if key.attr == "servos":
                    seen.append((key.index, value.position_rad))
                publish(key, value, stamp, valid)

            rig.bus._publisher.publish = spy  # type: ignore[method-assign]
            task = rig.start()
            await rig.cycles(1000)
            assert not task.done()
            assert len(seen) >= 6 * 990
            wrong = [(k, round(pos / STEP)) for k, pos in seen if round(pos / STEP) != 1000 + k + 1]
            assert not wrong
            snap = rig.store.snapshot()
            misses = 0
            for k in range(6):
                sid = k + 1
                assert snap.servos[k].value.position_rad == pytest.approx((1000 + sid) * STEP, abs=1e-12)
                assert snap.servos[k].value.speed_rad_s == pytest.approx(7 * sid * STEP, abs=1e-12)
                counters = rig.bus.servo_health(k).counters
                misses += sum(counters.get(c, 0) for c in ("missing", "corrupt", "wrong_length"))
            assert rig.bus.cycles == 1000
            assert 0 < misses < 6 * 1000 * 0.2
            assert rx.corrupted_bits > 0 and rx.dropped_chunks > 0

    run_virtual(main())


def test_physically_impossible_reply_is_refused_then_reseeded() -> None:
    """A checksum-valid reply whose position jumped further than the shaft can turn is held as stale; if the
    servo keeps saying so (it was re-homed, say), the third agreeing reply is taken."""

    async def main() -> None:
        async with ServoRig() as rig:
            _present(rig)
            rig.start()
            await rig.cycles(2)
            rig.servos[2].set_present(position=1500)  # +1300 steps in 2 ms: impossible below 650000 steps/s
            await rig.cycles(1)
            fb = rig.store.snapshot().servos[1].value
            assert fb.stale and fb.position_rad == pytest.approx(200 * STEP)
            assert rig.bus.servo_health(1).counters["implausible"] == 1
            await rig.cycles(2)
            fb = rig.store.snapshot().servos[1].value
            assert not fb.stale and fb.position_rad == pytest.approx(1500 * STEP)
            assert rig.bus.servo_health(1).counters["reseeds"] == 1
            rig.servos[3].set_present(position=300, speed=30000)  # no STS3032 turns 7 rev/s
            await rig.cycles(1)
            assert rig.store.snapshot().servos[2].value.stale

    run_virtual(main())


def test_power_cycled_servo_drops_out_and_rejoins_reconfigured() -> None:
    """Servo 3 browns out: silent for 0.2 s, then back with factory settings (return delay 500 µs, torque off).
    After 50 misses in a row it leaves the sync read (the others keep their timing), a PING finds it again,
    it is configured again and rejoins; the others never miss a cycle."""

    async def main() -> None:
        async with ServoRig() as rig:
            _present(rig)
            rig.start()
            await rig.cycles(5)
            rig.fake.faults[3] = Fault(drop=True)
            await rig.cycles(100)
            assert rig.store.snapshot().health["servo_bus/s2_r"].value.state is not DeviceState.OK
            sync_reads = [p for p in rig.fake.requests if p.instruction is Instruction.SYNC_READ]
            assert 3 not in sync_reads[-1].params[2:]  # dropped out
            s3 = rig.servos[3]
            s3.mem[7], s3.mem[40], s3.mem[33] = 250, 0, 0  # factory settings after the power cycle
            rig.fake.faults.clear()
            await rig.cycles(600)  # within the 1 s re-probe period
            assert s3.mem[7] == 0 and s3.mem[40] == 1 and s3.mem[33] == 1
            snap = rig.store.snapshot()
            assert not snap.servos[2].value.stale
            assert snap.health["servo_bus/s2_r"].value.state is not DeviceState.FAILED
            counters = rig.bus.health().counters
            assert counters["rejoined"] == 1
            for k in (0, 1, 3, 4, 5):
                assert "missing" not in rig.bus.servo_health(k).counters

    run_virtual(main())


def test_configure_and_safe_stop_on_a_dead_link_return_data() -> None:
    async def main() -> None:
        async with ServoRig(configure=False) as rig:
            await rig.link.host.close()
            setup = await rig.bus.configure()
            assert [r.state for r in setup] == [DeviceState.FAILED] * 6
            assert all("closed" in (r.reason or "") for r in setup)
            assert rig.store.snapshot().health["servo_bus"].value.state is DeviceState.FAILED
            assert await rig.bus.safe_stop(torque_off=True) is False
            assert rig.bus.health().state is DeviceState.FAILED

    run_virtual(main())


def test_feedback_decoder_fast_path_equals_decode_raw_on_random_windows() -> None:
    import math
    import random

    from aet_rt.devices.servo_model import FeedbackDecoder
    from protocols.sts import RAD_PER_STEP, decode_raw

    rng = random.Random(5)
    negatives = 0
    for address, length in [(56, 8), (56, 15), (58, 6), (60, 4), (56, 2)]:
        decoder = FeedbackDecoder(address, length)
        for _ in range(300):
            data = bytes(rng.randrange(256) for _ in range(length))
            unit = rng.choice([1.0, 50.0 / 0.732])
            # the decoder before its unrolled fast path
            raw = [None if s is None else decode_raw(s[0], data[s[1] : s[1] + s[0].size]) for s in decoder.slots]
            scales = (RAD_PER_STEP, unit * RAD_PER_STEP, 1e-3, 0.1, 1.0)
            want = [math.nan if r is None else r * k for r, k in zip(raw, scales, strict=True)]
            feedback, position = decoder.decode(data, unit, 3)
            got = [feedback.position_rad, feedback.speed_rad_s, feedback.load_fraction, feedback.voltage_v,
                   feedback.temperature_c]
            assert position == raw[0] and feedback.error_flags == 3
            assert all((math.isnan(w) and math.isnan(g)) or w == g for w, g in zip(want, got, strict=True))
            negatives += any(r is not None and r < 0 for r in raw)
    assert negatives > 100  # sign-magnitude registers with the sign bit set were exercised


def test_goal_speed_word_is_what_encode_raw_gives_for_the_clamped_speed() -> None:
    import random

    from aet_rt.devices.health import HealthTracker
    from aet_rt.devices.servo_model import ServoSlot
    from protocols.sts import RAD_PER_STEP, encode_raw, register

    reg = register("goal_speed")
    rng = random.Random(7)
    spec = servo_bus_config().servos[0]
    for unit in (1.0, 50.0 / 0.732, 0.01):  # 0.01: raw values beyond the register's range are clamped too
        slot = ServoSlot(spec, 0, 0, None, HealthTracker())
        slot.speed_unit = unit
        for _ in range(500):
            reel = rng.choice([0.0, -0.0, rng.uniform(-3, 3), rng.uniform(-1e4, 1e4)])
            slot.position_steps = rng.choice([None, 0, spec.limits.position_max_steps, spec.limits.position_min_steps])
            steps_s = spec.direction * reel / RAD_PER_STEP  # the cycle's encoding before the word fast path
            if abs(steps_s) > spec.limits.speed_max_steps_s:
                steps_s = math.copysign(spec.limits.speed_max_steps_s, steps_s)
            pos, lim = slot.position_steps, spec.limits
            if pos is not None and ((steps_s > 0 and pos >= lim.position_max_steps) or
                                    (steps_s < 0 and pos <= lim.position_min_steps)):
                steps_s = 0.0
            want = encode_raw(reg, max(reg.raw_min, min(reg.raw_max, round(steps_s / unit))))
            assert ServoBus._speed_word(slot, reel).to_bytes(2, "little") == want


def test_listening_and_reader_task_paths_give_the_same_cycles_stamps_and_counters() -> None:
    from aet_rt.transport.base import ListenableStream

    def scenario(listen: bool) -> list[Any]:
        async def main() -> list[Any]:
            async with ServoRig() as rig:
                if not listen:
                    await rig.bus.io.release()  # configure held it; swap in a reader-only view of the same link
                    rig.bus.io = rig.bus._make_io(LinkWithout(rig.bus.io.link, "listen", "unlisten"))  # type: ignore[arg-type]
                assert isinstance(rig.bus.io.link, ListenableStream) is listen
                _present(rig)
                rig.start()
                out: list[Any] = []
                for k, victim in enumerate([None, 2, None, 5, 5, None]):
                    if victim is not None:
                        rig.fake.faults[victim] = Fault(drop=k % 2 == 1, corrupt=k % 2 == 0, times=1,
                                                        only=Instruction.SYNC_READ)
                    await rig.cycles(1)
                    snap = rig.store.snapshot()
                    out.append([(s.stamp, s.value.stale, s.value.position_rad) for s in snap.servos])
                out.append([rig.bus.servo_health(k).counters for k in range(6)])
                out.append(rig.bus.cycles)
                return out

        return run_virtual(main())

    listened, read = scenario(True), scenario(False)
    assert listened == read
    assert any(stale for row in listened[:-2] for _, stale, _ in row)  # the faults did bite


def test_a_reply_timer_that_fires_early_waits_out_the_deadline() -> None:
    """uvloop rounds timers to the nearest ms of its cached loop time, so a reply time-out can fire up to ~1.5 ms
    before the deadline it was set for (modelled here by rounding the reply timers' delays the same way). A reply
    arriving inside its margin must still be taken, not counted missing because the timer came early."""

    async def main() -> None:
        loop = asyncio.get_running_loop()
        call_at = loop.call_at

        def early_call_at(when: float, callback: Any, *args: Any, **kwargs: Any) -> asyncio.TimerHandle:
            if getattr(callback, "__name__", "") == "_expire":  # as uvloop: whole ms from a loop time 0.7 ms stale
                now = loop.time() - 0.0007
                when = now + round((when - now) * 1000.0) / 1000.0
            return call_at(when, callback, *args, **kwargs)

        async with ServoRig() as rig:
            _present(rig)
            rig.start()
            await rig.cycles(1)
            loop.call_at = early_call_at  # type: ignore[method-assign]
            rig.servos[6].set_present(position=610)
            # the last reply (no later reply overtakes it), 0.2 ms late: inside the 0.3 ms margin
            rig.fake.faults[6] = Fault(delay_s=0.0002, times=1, only=Instruction.SYNC_READ)
            await rig.cycles(1)
            fb = rig.store.snapshot().servos[5].value
            assert not fb.stale and fb.position_rad == pytest.approx(610 * STEP)
            counters = rig.bus.health().counters
            assert counters.get("late", 0) == 0 and counters.get("missing", 0) == 0, counters

    run_virtual(main())


def test_fast_reply_record_equals_the_dataclass() -> None:
    from aet_rt.devices.sts_io import Reply, _reply
    from protocols.sts import ServoError, StatusPacket

    packet = StatusPacket(3, ServoError.OVERLOAD, b"\x01\x02")
    fast, slow = _reply(packet, 1.25), Reply(packet, 1.25)
    assert fast == slow and hash(fast) == hash(slow) and type(fast) is Reply
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.arrival = 2.0  # type: ignore[misc]
