"""ArduCopter flavour: its parameters, GUIDED without a stream, takeoff in GUIDED, thrust as climb rate and the
GUID_TIMEOUT hold — real bytes on virtual time."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np
import pytest

from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.sim.flight_board.ardupilot import ARDUPILOT_PARAMS, climb_rate
from aet_rt.sim.flight_board.autopilot import AutopilotConfig, Flavour
from aet_rt.sim.flight_board.modes import BoardMode
from protocols.mavlink import dialect
from tests.sim.flight_board_rig import BoardBench

D: Any = dialect
GUIDED, LOITER = 4, 5


def bench_run(body: Callable[[BoardBench], Awaitable[None]]) -> None:
    async def main() -> None:
        async with BoardBench(VirtualClock.current(), config=AutopilotConfig(flavour=Flavour.ARDUPILOT)) as bench:
            await body(bench)

    run_virtual(main())


async def _set_mode(b: BoardBench, number: int) -> int:
    return await b.gcs.command(D.MAV_CMD_DO_SET_MODE, D.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)


def _thrust(value: float) -> Any:
    return D.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, value)


def test_ardupilot_parameters_cast_to_float() -> None:
    async def body(b: BoardBench) -> None:
        b.gcs.send(D.MAVLink_param_request_list_message(1, 1))
        await b.clock.sleep(0.5)
        values = {v.param_id: v for v in b.gcs.of("PARAM_VALUE")}
        assert len(values) == len(ARDUPILOT_PARAMS)
        assert values["SYSID_THISMAV"].param_type == D.MAV_PARAM_TYPE_INT32
        assert values["SYSID_THISMAV"].param_value == 1.0  # ArduPilot casts, PX4 would send the bytes
        assert values["GUID_TIMEOUT"].param_value == pytest.approx(3.0)

    bench_run(body)


def test_guided_without_stream_takeoff_and_guided_hold() -> None:
    async def body(b: BoardBench) -> None:
        ok = D.MAV_RESULT_ACCEPTED
        assert await b.gcs.command(D.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == D.MAV_RESULT_DENIED  # not GUIDED
        assert await _set_mode(b, GUIDED) == ok  # no set-points needed
        assert await b.gcs.arm() == ok
        assert await b.gcs.command(D.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == ok  # param7: above home
        await b.clock.sleep(5.0)
        assert b.board.core.mode is BoardMode.OFFBOARD
        assert (await b.gcs.wait_for("HEARTBEAT")).custom_mode == GUIDED
        assert b.airframe.quad.state.position_m[2] == pytest.approx(2.0, abs=0.05)

    bench_run(body)


def test_thrust_is_a_climb_rate_and_stale_attitude_targets_give_way_to_a_hold() -> None:
    async def body(b: BoardBench) -> None:
        assert await _set_mode(b, GUIDED) == D.MAV_RESULT_ACCEPTED
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        assert await b.gcs.command(D.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.5) == D.MAV_RESULT_ACCEPTED
        await b.clock.sleep(4.0)
        thrust = 0.5
        stop = asyncio.Event()

        async def stream() -> None:
            while not stop.is_set():
                b.gcs.send(_thrust(thrust))
                await b.clock.sleep(0.05)

        streamer = asyncio.create_task(stream())
        z = b.airframe.quad.state.position_m
        await b.clock.sleep(1.0)
        start = float(z[2])
        await b.clock.sleep(2.0)
        assert float(z[2]) == pytest.approx(start, abs=0.05)  # 0.5 holds altitude
        thrust = 0.7  # 0.4 of WPNAV_SPEED_UP 2.5 m/s
        await b.clock.sleep(1.5)
        vz = [-m.vz for m in b.gcs.of("LOCAL_POSITION_NED", b.clock.now() - 0.5)]
        assert np.mean(vz) == pytest.approx(climb_rate(0.7, 2.5, 1.5), abs=0.05)
        stop.set()
        await streamer
        stopped = b.clock.now()
        await b.clock.sleep(3.5)
        event = next(e for e in b.board.core.events if "timed out" in e.what)
        assert event.time_s - stopped == pytest.approx(3.0, abs=0.1)  # GUID_TIMEOUT
        assert b.board.core.mode is BoardMode.OFFBOARD and b.board.core.armed  # GUIDED, no failsafe
        held = float(z[2])
        await b.clock.sleep(2.0)
        assert float(z[2]) == pytest.approx(held, abs=0.1)
        assert math.isclose(climb_rate(0.0, 2.5, 1.5), -1.5)

    bench_run(body)
