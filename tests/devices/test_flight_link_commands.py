"""FlightLink commands and parameters against the fake autopilot: ACK matching, retries, IN_PROGRESS, PARAM_*."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import all as mavlink

from aet_rt.devices.flight_commands import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    CommandOutcome,
    MavResult,
)
from aet_rt.devices.flight_modes import FlightMode
from aet_rt.devices.flight_param_client import ParamRejected, ParamTimeout
from aet_rt.devices.flight_params import ParamType
from aet_rt.runtime.testing import VirtualClock, virtual_test
from aet_rt.state import Fields
from tests.devices.fake_autopilot import ARDUPILOT, flight_rig

PARAMS = {
    "COM_OF_LOSS_T": (1.0, ParamType.REAL32),
    "MAV_SYS_ID": (1, ParamType.INT32),
    "SYS_AUTOSTART": (4001, ParamType.INT32),
    "COM_RC_IN_MODE": (1, ParamType.INT32),
    "MPC_XY_VEL_MAX": (12.0, ParamType.REAL32),
    "CAL_ACC0_ID": (-1, ParamType.INT32),
    "SENS_BOARD_ROT": (0, ParamType.INT32),
    "BAT1_N_CELLS": (4, ParamType.INT8),
}


@virtual_test
async def test_arm_accepted_and_heartbeat_shows_it(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        await clock.sleep(0.1)
        result = await rig.link.arm()
        assert result.accepted and result.attempts == 1 and result.command == MAV_CMD_COMPONENT_ARM_DISARM
        (cmd,) = rig.fake.received_of("COMMAND_LONG")
        assert (cmd.target_system, cmd.target_component, cmd.param1, cmd.param2, cmd.confirmation) == (1, 1, 1, 0, 0)
        await clock.sleep(1.0)
        assert rig.store.get(Fields.FLIGHT_BOARD).value.armed
        assert (await rig.link.disarm(force=True)).accepted
        assert rig.fake.received_of("COMMAND_LONG")[-1].param2 == 21196.0


@virtual_test
async def test_dropped_acks_retry_with_confirmation_then_time_out(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        await clock.sleep(0.1)
        rig.fake.knobs.drop_first[MAV_CMD_COMPONENT_ARM_DISARM] = 2
        result = await rig.link.arm()
        assert result.accepted and result.attempts == 3
        assert [m.confirmation for m in rig.fake.received_of("COMMAND_LONG")] == [0, 1, 2]
        rig.fake.knobs.drop_first[MAV_CMD_COMPONENT_ARM_DISARM] = 99
        t0 = clock.now()
        result = await rig.link.command_long(MAV_CMD_COMPONENT_ARM_DISARM, (0.0,), timeout=0.2, retries=3)
        elapsed = clock.now() - t0
        assert result.outcome is CommandOutcome.TIMEOUT and result.attempts == 4
        # waits 0.2, 0.3, 0.45, 0.675 s: bounded backoff, never above 4 × timeout
        assert elapsed == pytest.approx(0.2 + 0.3 + 0.45 + 0.675, abs=1e-6)
        assert rig.link.health.counters()["ack_timeouts"] == 2 + 4


@virtual_test
async def test_refusal_and_in_progress(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        await clock.sleep(0.1)
        rig.fake.knobs.refuse[MAV_CMD_COMPONENT_ARM_DISARM] = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        result = await rig.link.arm()
        assert result.outcome is CommandOutcome.REFUSED and result.result is MavResult.TEMPORARILY_REJECTED
        assert result.attempts == 1
        del rig.fake.knobs.refuse[MAV_CMD_COMPONENT_ARM_DISARM]
        rig.fake.knobs.in_progress[MAV_CMD_COMPONENT_ARM_DISARM] = 2.0  # longer than every ACK timeout
        t0 = clock.now()
        result = await rig.link.arm()
        assert result.accepted and result.progress == 50 and result.attempts == 1
        assert clock.now() - t0 == pytest.approx(2.0, abs=1e-6)
        assert len(rig.fake.received_of("COMMAND_LONG")) == 2  # not resent while IN_PROGRESS
        rig.fake.knobs.in_progress[MAV_CMD_COMPONENT_ARM_DISARM] = 10.0
        result = await rig.link.command_long(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), in_progress_timeout=1.0)
        assert result.outcome is CommandOutcome.TIMEOUT and result.result is MavResult.IN_PROGRESS


@virtual_test
async def test_acks_for_other_targets_or_commands_do_not_match(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        await clock.sleep(0.1)
        rig.fake.knobs.drop_first[MAV_CMD_COMPONENT_ARM_DISARM] = 99
        # an ACK addressed to another companion, and one for another command: neither completes the arm
        rig.fake.send(rig.fake.mav.command_ack_encode(MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 1, 190))
        rig.fake.send(rig.fake.mav.command_ack_encode(MAV_CMD_DO_SET_MODE, 0, 0, 0, 1, 191))
        result = await rig.link.command_long(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), timeout=0.1, retries=0)
        assert result.outcome is CommandOutcome.TIMEOUT
        assert rig.link.counters["unmatched_acks"] == 1


@virtual_test
async def test_set_mode_px4_offboard_needs_a_setpoint_stream(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        await clock.sleep(1.1)
        refused = await rig.link.set_mode(FlightMode.OFFBOARD)
        assert refused.outcome is CommandOutcome.NOT_SENT and "2 Hz" in (refused.detail or "")
        assert rig.fake.received_of("COMMAND_LONG") == []
        for _ in range(6):
            rig.link.send_attitude_target([1.0, 0.0, 0.0, 0.0], None, 0.4)
            await clock.sleep(0.1)
        result = await rig.link.set_mode(FlightMode.OFFBOARD)
        assert result.accepted
        (cmd,) = rig.fake.received_of("COMMAND_LONG")
        assert (cmd.command, cmd.param1, cmd.param2, cmd.param3) == (MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0)
        await clock.sleep(1.0)
        assert rig.store.get(Fields.FLIGHT_BOARD).value.mode == "OFFBOARD"
        assert (await rig.link.set_mode(FlightMode.HOLD)).accepted
        await clock.sleep(1.0)
        assert rig.store.get(Fields.FLIGHT_BOARD).value.mode == "AUTO.LOITER"


@virtual_test
async def test_set_mode_ardupilot_guided(clock: VirtualClock) -> None:
    async with flight_rig(autopilot=ARDUPILOT) as rig:
        await clock.sleep(1.1)
        assert (await rig.link.set_mode(FlightMode.OFFBOARD)).accepted  # no stream needed for GUIDED
        cmd = rig.fake.received_of("COMMAND_LONG")[-1]
        assert (cmd.param1, cmd.param2) == (1.0, 4.0)
        await clock.sleep(1.0)
        assert rig.store.get(Fields.FLIGHT_BOARD).value.mode == "GUIDED"


@virtual_test
async def test_set_mode_before_any_heartbeat_is_not_sent(clock: VirtualClock) -> None:
    async with flight_rig(rates={}) as rig:
        result = await rig.link.set_mode(FlightMode.LAND)
        assert result.outcome is CommandOutcome.NOT_SENT


@virtual_test
async def test_request_autopilot_version(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        await clock.sleep(0.1)
        msg = await rig.link.request_message("AUTOPILOT_VERSION")
        assert msg is not None and msg.uid == 42
        assert rig.link.autopilot_version is msg
        assert await rig.link.request_message("VFR_HUD") is None  # the fake cannot send it: DENIED


@virtual_test
async def test_get_and_set_params_px4_bytewise(clock: VirtualClock) -> None:
    async with flight_rig(params=dict(PARAMS)) as rig:
        await clock.sleep(1.1)
        p = await rig.link.get_param("SYS_AUTOSTART")
        assert (p.value, p.type, p.index, p.count) == (4001, ParamType.INT32, 2, len(PARAMS))
        assert (await rig.link.get_param("CAL_ACC0_ID")).value == -1
        assert (await rig.link.get_param("COM_OF_LOSS_T")).value == pytest.approx(1.0)
        p = await rig.link.set_param("COM_OF_LOSS_T", 0.5)
        assert p.value == 0.5 and rig.fake.params["COM_OF_LOSS_T"][0] == 0.5
        p = await rig.link.set_param("BAT1_N_CELLS", 6)
        assert p.value == 6 and rig.fake.params["BAT1_N_CELLS"][0] == 6
        assert (await rig.link.set_param("SYS_AUTOSTART", 4010)).value == 4010
        assert rig.fake.params["SYS_AUTOSTART"][0] == 4010
        rig.fake.knobs.readonly.add("MAV_SYS_ID")
        with pytest.raises(ParamRejected):
            await rig.link.set_param("MAV_SYS_ID", 7)
        with pytest.raises(ParamTimeout) as info:
            await rig.link.get_param("NO_SUCH_PARAM", timeout=0.1, retries=2)
        assert info.value.attempts == 3


@virtual_test
async def test_params_ardupilot_c_cast(clock: VirtualClock) -> None:
    params = {"GUID_OPTIONS": (8, ParamType.INT32), "WPNAV_SPEED": (500.0, ParamType.REAL32)}
    async with flight_rig(autopilot=ARDUPILOT, params=params) as rig:
        await clock.sleep(1.1)
        assert (await rig.link.get_param("GUID_OPTIONS")).value == 8
        await rig.link.set_param("GUID_OPTIONS", 9)
        assert rig.fake.params["GUID_OPTIONS"][0] == 9
        sent = rig.fake.received_of("PARAM_SET")[-1]
        assert sent.param_value == 9.0  # the number itself, not its bytes


@virtual_test
async def test_param_read_retried_when_the_reply_is_lost(clock: VirtualClock) -> None:
    async with flight_rig(params=dict(PARAMS)) as rig:
        await clock.sleep(1.1)
        rig.fake.knobs.silent = True
        task = clock.loop.create_task(rig.link.get_param("MAV_SYS_ID", timeout=0.2, retries=3))
        await clock.sleep(0.15)  # the first request (t = 0) goes unanswered, the retry at 0.2 s is answered
        rig.fake.knobs.silent = False
        p = await task
        assert p.value == 1 and len(rig.fake.received_of("PARAM_REQUEST_READ")) == 2


@virtual_test
async def test_list_params_rerequests_missing_indices(clock: VirtualClock) -> None:
    async with flight_rig(params=dict(PARAMS)) as rig:
        await clock.sleep(1.1)
        rig.fake.knobs.list_skip = {1, 5}
        listing = await rig.link.list_params()
        assert listing.complete and listing.count == len(PARAMS) and listing.rerequested == 2
        assert sorted(listing.params) == sorted(PARAMS)
        assert listing.params["CAL_ACC0_ID"].value == -1
        reads = rig.fake.received_of("PARAM_REQUEST_READ")
        assert sorted(m.param_index for m in reads) == [1, 5]


@virtual_test
async def test_list_params_reports_indices_that_never_come(clock: VirtualClock) -> None:
    async with flight_rig(params=dict(PARAMS)) as rig:
        await clock.sleep(1.1)
        rig.fake.knobs.list_skip = {3}
        real_read = rig.fake._param_read
        rig.fake._param_read = lambda msg: None if msg.param_index == 3 else real_read(msg)  # type: ignore[method-assign]
        listing = await rig.link.list_params(retries=2)
        assert not listing.complete and listing.missing == (3,)
        assert len(rig.fake.received_of("PARAM_REQUEST_READ")) == 2
        assert len(listing.params) == len(PARAMS) - 1


@virtual_test
async def test_offboard_without_a_setpoint_stream_is_counted(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        for _ in range(15):
            rig.link.send_attitude_target([1.0, 0.0, 0.0, 0.0], None, 0.4)
            await clock.sleep(0.1)
        assert (await rig.link.set_mode(FlightMode.OFFBOARD)).accepted
        for _ in range(15):
            rig.link.send_attitude_target([1.0, 0.0, 0.0, 0.0], None, 0.4)
            await clock.sleep(0.1)
        assert rig.link.counters["offboard_stream_gaps"] == 0
        await clock.sleep(1.5)  # the controller stopped sending
        assert rig.link.counters["offboard_stream_gaps"] == 1
        assert "2 Hz" in (rig.store.get(Fields.health("flight_board")).value.last_error or "")


@virtual_test
async def test_list_request_lost_is_sent_again(clock: VirtualClock) -> None:
    async with flight_rig(params=dict(PARAMS)) as rig:
        await clock.sleep(1.1)
        rig.fake.knobs.silent = True
        task = clock.loop.create_task(rig.link.list_params(quiet=0.3))
        await clock.sleep(0.2)
        rig.fake.knobs.silent = False
        listing = await task
        assert listing.complete and listing.rerequested == 0
        assert len(rig.fake.received_of("PARAM_REQUEST_LIST")) == 2


@virtual_test
async def test_concurrent_commands_each_get_their_own_ack(clock: VirtualClock) -> None:
    import asyncio

    from aet_rt.devices.flight_commands import MAV_CMD_SET_MESSAGE_INTERVAL

    async with flight_rig() as rig:
        await clock.sleep(1.1)
        rig.fake.knobs.in_progress[MAV_CMD_COMPONENT_ARM_DISARM] = 0.5
        rig.fake.knobs.refuse[MAV_CMD_SET_MESSAGE_INTERVAL] = mavlink.MAV_RESULT_UNSUPPORTED
        arm, interval, second_arm = await asyncio.gather(
            rig.link.arm(), rig.link.set_message_interval("SYS_STATUS", 2.0), rig.link.arm())
        assert arm.accepted and arm.progress == 50
        assert interval.outcome is CommandOutcome.REFUSED and interval.result is MavResult.UNSUPPORTED
        assert second_arm.accepted
        arms = [t for t, m in rig.fake.received if m.get_type() == "COMMAND_LONG" and m.command == 400]
        assert arms[1] - arms[0] == pytest.approx(0.5, abs=1e-6)  # the same command waits for the first to finish
