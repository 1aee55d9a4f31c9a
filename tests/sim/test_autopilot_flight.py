"""Flight-board emulator, flight side: offboard control, takeoff/land and the offboard-loss failsafe, closed
through real MAVLink bytes on virtual time with the board's own cascade flying a bare Quadrotor."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np
import pytest

from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.sim.flight_board.modes import BoardMode, Px4AutoSub, Px4Main
from protocols.mavlink import dialect
from tests.sim.flight_board_rig import BoardBench

D: Any = dialect
IGNORE_RATES = 1 | 2 | 4
POSITION_AND_YAW = 8 | 16 | 32 | 64 | 128 | 256 | 2048  # use x, y, z and yaw only


def bench_run(body: Callable[[BoardBench], Awaitable[None]]) -> None:
    async def main() -> None:
        async with BoardBench(VirtualClock.current()) as bench:
            await body(bench)

    run_virtual(main())


def _position_setpoint(x: float, y: float, z: float, yaw: float) -> Any:
    return D.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, D.MAV_FRAME_LOCAL_NED, POSITION_AND_YAW, x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0
    )


async def _stream(b: BoardBench, make: Callable[[], Any], period: float, stop: asyncio.Event) -> None:
    while not stop.is_set():
        b.gcs.send(make())
        await b.clock.sleep(period)


async def _go_offboard(b: BoardBench) -> None:
    await b.clock.sleep(0.6)  # set-points streaming for > 0.5 s first, as PX4 requires
    assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == D.MAV_RESULT_ACCEPTED
    assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED


class AltitudeHold:
    """The companion's own altitude loop: level attitude, thrust from LOCAL_POSITION_NED (PID on altitude along
    a 0.5 m/s climb ramp)."""

    def __init__(self, b: BoardBench, target_alt_m: float) -> None:
        self.b = b
        self.target = target_alt_m
        self.integral = 0.0
        self.seen = 0
        self.armed_at: float | None = None

    def setpoint(self) -> Any:
        positions = self.b.gcs.of("LOCAL_POSITION_NED")
        thrust = 0.3
        if positions and self.b.board.core.armed:
            now = self.b.clock.now()
            self.armed_at = now if self.armed_at is None else self.armed_at
            ramp = min(self.target, 0.5 * (now - self.armed_at))
            ramp_speed = 0.5 if ramp < self.target else 0.0
            pos = positions[-1]
            error, climb_error = ramp + pos.z, ramp_speed + pos.vz
            if len(positions) > self.seen:
                self.integral = float(np.clip(self.integral + 0.02 * 0.08 * error, -0.2, 0.2))
                self.seen = len(positions)
            # A rough hover guess (the companion's own), the integrator takes up the rest; ζ ≈ 1.
            thrust = float(np.clip(0.42 + self.integral + 0.15 * error + 0.15 * climb_error, 0.0, 1.0))
        q = [math.cos(0.25), 0.0, 0.0, math.sin(0.25)]  # heading 0.5 rad NED
        return D.MAVLink_set_attitude_target_message(0, 1, 1, IGNORE_RATES, q, 0, 0, 0, thrust)


def test_offboard_attitude_thrust_hover_holds_altitude() -> None:
    async def body(b: BoardBench) -> None:
        assert await b.gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL, D.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000) == 0
        hold, stop = AltitudeHold(b, 1.5), asyncio.Event()
        streamer = asyncio.create_task(_stream(b, hold.setpoint, 0.02, stop))
        await _go_offboard(b)
        await b.clock.sleep(10.0)
        t = b.clock.now()
        await b.clock.sleep(3.0)
        stop.set()
        await streamer
        alts = [-m.z for m in b.gcs.of("LOCAL_POSITION_NED", t)]
        assert len(alts) > 100
        assert max(abs(a - 1.5) for a in alts) < 0.03
        s = b.airframe.quad.state
        assert abs(s.position_m[2] - 1.5) < 0.05
        yaws = [m.yaw for m in b.gcs.of("ATTITUDE", t)]
        assert max(abs(y - 0.5) for y in yaws) < 0.02
        assert float(np.linalg.norm(s.position_m[:2])) < 0.3  # level attitude: little drift

    bench_run(body)


def test_offboard_position_target_reached() -> None:
    async def body(b: BoardBench) -> None:
        stop = asyncio.Event()
        streamer = asyncio.create_task(_stream(b, lambda: _position_setpoint(2.0, -1.0, -2.0, -0.7), 0.05, stop))
        await _go_offboard(b)
        await b.clock.sleep(9.0)
        pos = (await b.gcs.wait_for("LOCAL_POSITION_NED"))
        att = (await b.gcs.wait_for("ATTITUDE"))
        stop.set()
        await streamer
        assert (pos.x, pos.y, pos.z) == pytest.approx((2.0, -1.0, -2.0), abs=0.1)
        assert math.hypot(pos.vx, pos.vy) < 0.1 and abs(pos.vz) < 0.1
        assert att.yaw == pytest.approx(-0.7, abs=0.03)
        world = b.airframe.quad.state.position_m  # NED x north = world y, NED y east = world x
        assert (world[0], world[1], world[2]) == pytest.approx((-1.0, 2.0, 2.0), abs=0.1)

    bench_run(body)


async def _hover_then_stop(b: BoardBench, alt: float) -> float:
    stop = asyncio.Event()
    streamer = asyncio.create_task(_stream(b, lambda: _position_setpoint(0.0, 0.0, -alt, 0.0), 0.05, stop))
    await _go_offboard(b)
    await b.clock.sleep(6.0)
    stop.set()
    await streamer
    return b.clock.now()


def test_offboard_loss_lands_and_disarms() -> None:
    async def body(b: BoardBench) -> None:
        b.board.params.set("COM_OBL_RC_ACT", 4, D.MAV_PARAM_TYPE_INT32)  # land
        stopped = await _hover_then_stop(b, 3.0)
        await b.clock.sleep(0.9)
        assert b.board.core.mode is BoardMode.OFFBOARD  # COM_OF_LOSS_T is 1 s
        await b.clock.sleep(0.3)
        assert b.board.core.mode is BoardMode.LAND
        event = next(e for e in b.board.core.events if e.what.startswith("offboard lost"))
        assert event.time_s - stopped == pytest.approx(1.0, abs=0.06)
        hb = await b.gcs.wait_for("HEARTBEAT")
        assert hb.custom_mode == Px4Main.AUTO << 16 | Px4AutoSub.LAND << 24
        assert hb.system_status == D.MAV_STATE_CRITICAL  # PX4 reports an active failsafe so
        await b.clock.sleep(2.0)
        descent = [m.vz for m in b.gcs.of("LOCAL_POSITION_NED", b.clock.now() - 1.0)]
        assert np.mean(descent) == pytest.approx(0.7, abs=0.05)  # MPC_LAND_SPEED, NED z down
        states = b.gcs.of("EXTENDED_SYS_STATE", b.clock.now() - 1.0)
        assert states and all(s.landed_state == D.MAV_LANDED_STATE_LANDING for s in states)
        await b.clock.sleep(6.0)
        assert b.airframe.quad.state.on_ground and not b.board.core.armed
        hb = await b.gcs.wait_for("HEARTBEAT")
        assert not hb.base_mode & D.MAV_MODE_FLAG_SAFETY_ARMED
        landed = await b.gcs.wait_for("EXTENDED_SYS_STATE")
        assert landed.landed_state == D.MAV_LANDED_STATE_ON_GROUND
        touchdown = next(e for e in b.board.core.events if e.what.startswith("disarmed"))
        assert touchdown.what == "disarmed (landed)"

    bench_run(body)


def test_offboard_loss_default_holds_position() -> None:
    async def body(b: BoardBench) -> None:
        await _hover_then_stop(b, 2.0)
        await b.clock.sleep(4.0)
        assert b.board.core.mode is BoardMode.POSCTL and b.board.core.armed  # COM_OBL_RC_ACT 0
        assert b.airframe.quad.state.position_m == pytest.approx([0.0, 0.0, 2.0], abs=0.1)

    bench_run(body)


def test_takeoff_to_mis_takeoff_alt_then_land() -> None:
    async def body(b: BoardBench) -> None:
        b.board.params.set("MIS_TAKEOFF_ALT", 1.8, D.MAV_PARAM_TYPE_REAL32)
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        nan = math.nan
        assert await b.gcs.command(D.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan) == D.MAV_RESULT_ACCEPTED
        await b.clock.sleep(1.0)
        assert (await b.gcs.wait_for("EXTENDED_SYS_STATE")).landed_state == D.MAV_LANDED_STATE_TAKEOFF
        await b.clock.sleep(5.0)
        assert b.board.core.mode is BoardMode.HOLD
        assert b.airframe.quad.state.position_m[2] == pytest.approx(1.8, abs=0.05)
        assert (await b.gcs.wait_for("EXTENDED_SYS_STATE")).landed_state == D.MAV_LANDED_STATE_IN_AIR
        assert (await b.gcs.wait_for("GLOBAL_POSITION_INT")).relative_alt == pytest.approx(1800, abs=50)
        assert await b.gcs.command(D.MAV_CMD_NAV_LAND) == D.MAV_RESULT_ACCEPTED
        await b.clock.sleep(6.0)
        assert b.airframe.quad.state.on_ground and not b.board.core.armed

    bench_run(body)


def test_a_board_that_landed_in_land_mode_arms_again() -> None:
    """PX4 refuses to arm in LAND, and a disarm returns to the last mode asked for that allows arming (PX4's
    UserModeIntention): MAVSDK's takeoff_and_land example run twice needs exactly this."""

    async def body(b: BoardBench) -> None:
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        nan = math.nan
        assert await b.gcs.command(D.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan) == D.MAV_RESULT_ACCEPTED
        await b.clock.sleep(6.0)
        assert b.board.core.mode is BoardMode.HOLD
        assert await b.gcs.command(D.MAV_CMD_NAV_LAND) == D.MAV_RESULT_ACCEPTED
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED  # already armed: nothing to refuse
        await b.clock.sleep(8.0)
        assert b.airframe.quad.state.on_ground and not b.board.core.armed
        assert b.board.core.mode is BoardMode.HOLD  # out of LAND, into the take-off's HOLD
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        assert b.board.core.armed

    bench_run(body)


def test_arming_in_land_is_refused() -> None:
    async def body(b: BoardBench) -> None:
        assert await b.gcs.command(D.MAV_CMD_NAV_LAND) == D.MAV_RESULT_ACCEPTED
        assert b.board.core.mode is BoardMode.LAND
        assert await b.gcs.arm() == D.MAV_RESULT_DENIED
        assert not b.board.core.armed

    bench_run(body)


def test_body_rate_setpoint_turns_at_commanded_rate() -> None:
    async def body(b: BoardBench) -> None:
        stop = asyncio.Event()
        hover = asyncio.create_task(_stream(b, lambda: _position_setpoint(0.0, 0.0, -1.5, 0.0), 0.05, stop))
        await _go_offboard(b)
        await b.clock.sleep(4.0)
        stop.set()
        await hover
        # yaw rate 0.5 rad/s (FRD z down: positive turns clockwise seen from above), roll/pitch rates 0
        rate_sp = lambda: D.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0.5, 0.46)  # noqa: E731
        stop = asyncio.Event()
        turn = asyncio.create_task(_stream(b, rate_sp, 0.02, stop))
        await b.clock.sleep(1.0)
        t = b.clock.now()
        await b.clock.sleep(1.0)
        stop.set()
        await turn
        rates = [m.yawspeed for m in b.gcs.of("ATTITUDE", t)]
        assert np.mean(rates) == pytest.approx(0.5, abs=0.03)
        assert b.airframe.quad.state.rates_rad_s[2] == pytest.approx(-0.5, abs=0.05)  # FLU z up

    bench_run(body)


def test_offboard_loss_return_to_launch() -> None:
    async def body(b: BoardBench) -> None:
        b.board.params.set("COM_OBL_RC_ACT", 3, D.MAV_PARAM_TYPE_INT32)  # return
        stop = asyncio.Event()
        away = asyncio.create_task(_stream(b, lambda: _position_setpoint(2.0, 1.5, -2.0, 0.0), 0.05, stop))
        await _go_offboard(b)
        await b.clock.sleep(6.0)
        stop.set()
        await away
        await b.clock.sleep(1.2)
        assert b.board.core.mode is BoardMode.RTL
        await b.clock.sleep(4.0)
        s = b.airframe.quad.state
        assert float(np.linalg.norm(s.position_m[:2])) < 0.3  # back over home
        await b.clock.sleep(6.0)
        assert s.on_ground and not b.board.core.armed
        assert any(e.what == "disarmed (landed)" for e in b.board.core.events)  # landed in LAND, disarmed there
        assert b.board.core.mode is BoardMode.OFFBOARD  # then back to the mode asked for, as PX4 does

    bench_run(body)


def test_offboard_loss_timeout_follows_com_of_loss_t_set_over_mavlink() -> None:
    async def body(b: BoardBench) -> None:
        echo = b.gcs.wait_for("PARAM_VALUE")
        b.gcs.send(D.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 2.0, D.MAV_PARAM_TYPE_REAL32))
        assert (await echo).param_value == pytest.approx(2.0)
        b.board.params.set("COM_OBL_RC_ACT", 5, D.MAV_PARAM_TYPE_INT32)  # hold
        stopped = await _hover_then_stop(b, 1.5)
        await b.clock.sleep(1.9)
        assert b.board.core.mode is BoardMode.OFFBOARD
        await b.clock.sleep(0.3)
        assert b.board.core.mode is BoardMode.HOLD
        event = next(e for e in b.board.core.events if e.what.startswith("offboard lost"))
        assert event.time_s - stopped == pytest.approx(2.0, abs=0.06)
        hb = await b.gcs.wait_for("HEARTBEAT")
        assert hb.custom_mode == Px4Main.AUTO << 16 | Px4AutoSub.LOITER << 24
        await b.clock.sleep(2.0)
        assert b.airframe.quad.state.position_m == pytest.approx([0.0, 0.0, 1.5], abs=0.1)

    bench_run(body)


@pytest.mark.parametrize("tick", ["sleep", "tick-source"])
def test_a_stalled_loop_skips_ticks_counts_them_and_keeps_flying(tick: str) -> None:
    from aet_rt.runtime import VirtualTick

    async def main() -> None:
        source = VirtualTick(1e-3) if tick == "tick-source" else None
        async with BoardBench(VirtualClock.current(), tick=source) as b:
            assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
            assert await b.gcs.command(D.MAV_CMD_NAV_TAKEOFF) == D.MAV_RESULT_ACCEPTED
            await b.clock.sleep(6.0)
            assert b.board.counters.skipped_ticks == 0
            b.clock.advance(0.05)  # the VM stalls the guest for 50 ms (DESIGN §3)
            await b.clock.sleep(3.0)
            assert b.board.counters.skipped_ticks == pytest.approx(50, abs=1)
            assert b.airframe.quad.state.position_m[2] == pytest.approx(2.5, abs=0.05)

    run_virtual(main())
