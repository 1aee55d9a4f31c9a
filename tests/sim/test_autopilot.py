"""Flight-board emulator, protocol side: real MAVLink bytes over a MemoryLink on virtual time."""

from __future__ import annotations

import itertools
import math
import struct
from collections.abc import Awaitable, Callable
from typing import Any

import pytest

from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.sim.flight_board.autopilot import AutopilotConfig, Flavour
from aet_rt.sim.flight_board.modes import BoardMode, ModeTable, Px4AutoSub, Px4Main
from aet_rt.sim.flight_board.params import PX4_PARAMS
from protocols.mavlink import SigningPolicy, dialect
from tests.sim.flight_board_rig import BoardBench

D: Any = dialect


def bench_run(body: Callable[[BoardBench], Awaitable[None]], **kwargs: Any) -> None:
    async def main() -> None:
        async with BoardBench(VirtualClock.current(), **kwargs) as bench:
            await body(bench)

    run_virtual(main())


def test_heartbeat_content_and_rate() -> None:
    async def body(b: BoardBench) -> None:
        await b.clock.sleep(10.0)
        beats = b.gcs.of("HEARTBEAT")
        times = b.gcs.times("HEARTBEAT")
        assert 10 <= len(beats) <= 11
        assert all(0.99 < t1 - t0 < 1.01 for t0, t1 in itertools.pairwise(times))
        hb = beats[-1]
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert (hb.type, hb.autopilot) == (D.MAV_TYPE_QUADROTOR, D.MAV_AUTOPILOT_PX4)
        posctl = D.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | D.MAV_MODE_FLAG_STABILIZE_ENABLED
        posctl |= D.MAV_MODE_FLAG_GUIDED_ENABLED
        assert hb.base_mode == D.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | posctl
        assert not hb.base_mode & D.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == D.MAV_STATE_STANDBY
        assert hb.custom_mode == Px4Main.POSCTL << 16
        assert hb.get_msgbuf()[0] == 0xFD  # a MAVLink 2 frame
        assert b.gcs.codec.counters.checksum_errors == 0

    bench_run(body)


def test_armed_heartbeat_and_time_boot_ms() -> None:
    async def body(b: BoardBench) -> None:
        await b.clock.sleep(1.5)
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        hb = await b.gcs.wait_for("HEARTBEAT")
        assert hb.base_mode & D.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == D.MAV_STATE_ACTIVE
        att = await b.gcs.wait_for("ATTITUDE")
        assert abs(att.time_boot_ms / 1000.0 - b.clock.now()) < 0.01

    bench_run(body)


def _count_rate(b: BoardBench, name: str, since: float, until: float) -> float:
    n = len([t for t in b.gcs.times(name, since) if t < until])
    return n / (until - since)


def test_set_message_interval_changes_stream_rate() -> None:
    async def body(b: BoardBench) -> None:
        await b.clock.sleep(2.0)
        assert _count_rate(b, "ATTITUDE", 0.5, 2.0) == pytest.approx(20.0, abs=1.0)
        assert not b.gcs.of("HIGHRES_IMU")
        ok = D.MAV_RESULT_ACCEPTED
        assert await b.gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL, D.MAVLINK_MSG_ID_ATTITUDE, 4000) == ok
        assert await b.gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL, D.MAVLINK_MSG_ID_HIGHRES_IMU, 10000) == ok
        t0 = b.clock.now() + 0.1
        await b.clock.sleep(2.1)
        assert _count_rate(b, "ATTITUDE", t0, t0 + 2.0) == pytest.approx(250.0, abs=2.0)
        assert _count_rate(b, "HIGHRES_IMU", t0, t0 + 2.0) == pytest.approx(100.0, abs=1.0)
        assert await b.gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL, D.MAVLINK_MSG_ID_ATTITUDE, -1) == ok
        assert await b.gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL, D.MAVLINK_MSG_ID_HIGHRES_IMU, 0) == ok
        t1 = b.clock.now() + 0.01
        await b.clock.sleep(1.0)
        assert not b.gcs.of("ATTITUDE", t1) and not b.gcs.of("HIGHRES_IMU", t1)
        interval = b.gcs.wait_for("MESSAGE_INTERVAL")
        assert await b.gcs.command(D.MAV_CMD_GET_MESSAGE_INTERVAL, D.MAVLINK_MSG_ID_ATTITUDE) == ok
        assert (await interval).interval_us == -1
        unknown = await b.gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL, D.MAVLINK_MSG_ID_HIL_STATE, 1000)
        assert unknown == D.MAV_RESULT_DENIED

    bench_run(body)


def test_imu_messages_read_gravity_in_frd() -> None:
    async def body(b: BoardBench) -> None:
        for msgid in (D.MAVLINK_MSG_ID_HIGHRES_IMU, D.MAVLINK_MSG_ID_SCALED_IMU, D.MAVLINK_MSG_ID_RAW_IMU):
            assert await b.gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 5000) == D.MAV_RESULT_ACCEPTED
        await b.clock.sleep(0.5)
        hi = b.gcs.of("HIGHRES_IMU")[-1]
        assert hi.zacc == pytest.approx(-9.80665, abs=0.1) and abs(hi.xacc) < 0.1
        assert math.hypot(hi.xmag, hi.ymag, hi.zmag) == pytest.approx(0.4776, abs=0.01)
        assert b.gcs.of("SCALED_IMU")[-1].zacc == pytest.approx(-1000, abs=15)
        assert b.gcs.of("RAW_IMU")[-1].zacc == pytest.approx(-2048, abs=30)

    bench_run(body)


def test_request_message_one_shots() -> None:
    async def body(b: BoardBench) -> None:
        version = b.gcs.wait_for("AUTOPILOT_VERSION")
        request = D.MAV_CMD_REQUEST_MESSAGE
        assert await b.gcs.command(request, D.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == D.MAV_RESULT_ACCEPTED
        caps = (await version).capabilities
        for flag in ("MAVLINK2", "PARAM_FLOAT", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "COMMAND_INT"):
            assert caps & getattr(D, f"MAV_PROTOCOL_CAPABILITY_{flag}"), flag
        home = b.gcs.wait_for("HOME_POSITION")
        assert await b.gcs.command(request, D.MAVLINK_MSG_ID_HOME_POSITION) == D.MAV_RESULT_ACCEPTED
        assert (await home).latitude == pytest.approx(473977420, abs=2)
        assert await b.gcs.command(request, D.MAVLINK_MSG_ID_HIL_STATE) == D.MAV_RESULT_DENIED
        legacy = D.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        assert await b.gcs.command(legacy, 1) == D.MAV_RESULT_ACCEPTED

    bench_run(body)


def test_every_command_is_acknowledged_unknown_unsupported() -> None:
    async def body(b: BoardBench) -> None:
        assert await b.gcs.command(D.MAV_CMD_DO_SET_SERVO, 1, 1500) == D.MAV_RESULT_UNSUPPORTED
        assert await b.gcs.command(31999) == D.MAV_RESULT_UNSUPPORTED
        ack = b.gcs.wait_for("COMMAND_ACK")
        b.gcs.send(D.MAVLink_command_int_message(1, 1, 0, D.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        assert (await ack).command == D.MAV_CMD_NAV_LAND
        before = len(b.gcs.of("COMMAND_ACK"))
        b.gcs.send(D.MAVLink_command_long_message(7, 1, D.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0))
        await b.clock.sleep(0.5)
        assert len(b.gcs.of("COMMAND_ACK")) == before  # addressed to another system: not ours to answer
        assert b.board.counters.ignored_not_for_us == 1

    bench_run(body)


def _param_value(msg: Any) -> float:
    if msg.param_type == D.MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", msg.param_value))[0])
    return float(msg.param_value)


def test_param_list_read_set() -> None:
    async def body(b: BoardBench) -> None:
        b.gcs.send(D.MAVLink_param_request_list_message(1, 1))
        await b.clock.sleep(0.5)
        values = b.gcs.of("PARAM_VALUE")
        assert len(values) == len(PX4_PARAMS) >= 30
        assert sorted(v.param_index for v in values) == list(range(len(PX4_PARAMS)))
        assert {v.param_count for v in values} == {len(PX4_PARAMS)}
        by_name = {v.param_id: v for v in values}
        assert by_name["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)
        assert by_name["SYS_AUTOSTART"].param_type == D.MAV_PARAM_TYPE_INT32
        assert _param_value(by_name["SYS_AUTOSTART"]) == 4001  # PX4 bytewise int encoding
        reply = b.gcs.wait_for("PARAM_VALUE")
        b.gcs.send(D.MAVLink_param_request_read_message(1, 1, b"MPC_LAND_SPEED", -1))
        assert (await reply).param_value == pytest.approx(0.7)
        reply = b.gcs.wait_for("PARAM_VALUE")
        b.gcs.send(D.MAVLink_param_request_read_message(1, 1, b"", 0))
        assert (await reply).param_id == PX4_PARAMS[0].name
        reply = b.gcs.wait_for("PARAM_VALUE")
        b.gcs.send(D.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 4.0, D.MAV_PARAM_TYPE_REAL32))
        assert (await reply).param_value == pytest.approx(4.0)
        assert b.board.params["MIS_TAKEOFF_ALT"] == pytest.approx(4.0)
        int_wire = struct.unpack("<f", struct.pack("<i", 4))[0]
        reply = b.gcs.wait_for("PARAM_VALUE")
        b.gcs.send(D.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", int_wire, D.MAV_PARAM_TYPE_INT32))
        assert _param_value(await reply) == 4 and b.board.params["COM_OBL_RC_ACT"] == 4

    bench_run(body)


def test_param_set_refusals_echo_value_in_force() -> None:
    async def body(b: BoardBench) -> None:
        refusals = [
            (b"MIS_TAKEOFF_ALT", 4.0, D.MAV_PARAM_TYPE_INT32),  # wrong type
            (b"MIS_TAKEOFF_ALT", 500.0, D.MAV_PARAM_TYPE_REAL32),  # out of range
            (b"MIS_TAKEOFF_ALT", math.nan, D.MAV_PARAM_TYPE_REAL32),
        ]
        for name, value, kind in refusals:
            reply = b.gcs.wait_for("PARAM_VALUE")
            b.gcs.send(D.MAVLink_param_set_message(1, 1, name, value, kind))
            assert (await reply).param_value == pytest.approx(2.5)
        b.gcs.send(D.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, D.MAV_PARAM_TYPE_REAL32))
        await b.clock.sleep(0.2)
        assert b.board.counters.refused_params == 4
        assert b.board.params["MIS_TAKEOFF_ALT"] == 2.5

    bench_run(body)


def test_arm_disarm_acks_and_refusals() -> None:
    async def body(b: BoardBench) -> None:
        ok, denied = D.MAV_RESULT_ACCEPTED, D.MAV_RESULT_DENIED
        assert await b.gcs.set_mode_px4(Px4Main.AUTO, Px4AutoSub.LAND) == ok
        assert await b.gcs.arm() == denied  # not armable in AUTO.LAND
        assert not b.board.core.armed
        assert await b.gcs.arm(force=True) == ok  # 21196 skips the checks
        assert await b.gcs.arm(False) == ok and not b.board.core.armed
        assert await b.gcs.set_mode_px4(Px4Main.POSCTL) == ok
        assert await b.gcs.arm() == ok and b.board.core.armed
        assert await b.gcs.arm(False) == ok and not b.board.core.armed
        b.airframe.quad.state.position_m[2] = 3.0  # airborne (dropped in by hand): arming refused
        b.airframe.quad.state.on_ground = False
        b.airframe.quad.ground_z_m = -100.0
        assert await b.gcs.arm() == denied
        assert await b.gcs.command(D.MAV_CMD_COMPONENT_ARM_DISARM, 2.0) == denied

    bench_run(body)


def test_disarm_in_air_needs_force() -> None:
    async def body(b: BoardBench) -> None:
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        assert await b.gcs.command(D.MAV_CMD_NAV_TAKEOFF) == D.MAV_RESULT_ACCEPTED
        await b.clock.sleep(1.5)
        assert not b.airframe.quad.state.on_ground
        assert await b.gcs.arm(False) == D.MAV_RESULT_DENIED and b.board.core.armed
        assert await b.gcs.arm(False, force=True) == D.MAV_RESULT_ACCEPTED and not b.board.core.armed

    bench_run(body)


def _attitude_setpoint(thrust: float = 0.3) -> Any:
    return D.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, thrust)


def test_offboard_needs_a_set_point_within_com_of_loss_t() -> None:
    """PX4's commander (OffboardChecks): OFFBOARD is accepted while the newest set-point is younger than
    COM_OF_LOSS_T (1 s); one is enough, as MAVSDK's offboard.start() expects."""

    async def body(b: BoardBench) -> None:
        rejected, ok = D.MAV_RESULT_TEMPORARILY_REJECTED, D.MAV_RESULT_ACCEPTED
        assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == rejected
        b.gcs.send(_attitude_setpoint())
        await b.clock.sleep(1.2)
        assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == rejected  # the only one is too old
        b.gcs.send(_attitude_setpoint())
        await b.clock.sleep(0.05)
        assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == ok
        hb = await b.gcs.wait_for("HEARTBEAT")
        assert hb.custom_mode == Px4Main.OFFBOARD << 16
        assert await b.gcs.set_mode_px4(99) == D.MAV_RESULT_DENIED

    bench_run(body)


def test_offboard_with_a_warm_up_wants_a_stream_faster_than_2_hz() -> None:
    async def body(b: BoardBench) -> None:
        rejected, ok = D.MAV_RESULT_TEMPORARILY_REJECTED, D.MAV_RESULT_ACCEPTED
        assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == rejected
        for _ in range(3):  # 1 Hz is too slow
            b.gcs.send(_attitude_setpoint())
            await b.clock.sleep(1.0)
        assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == rejected
        for _ in range(4):  # 10 Hz, but only for 0.3 s
            b.gcs.send(_attitude_setpoint())
            await b.clock.sleep(0.1)
        assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == rejected
        for _ in range(8):
            b.gcs.send(_attitude_setpoint())
            await b.clock.sleep(0.1)
        assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == ok

    bench_run(body, config=AutopilotConfig(offboard_warmup_s=0.5))


def test_mode_table_round_trips() -> None:
    for flavour in Flavour:
        table = ModeTable(flavour)
        for mode in BoardMode:
            custom = table.custom_mode(mode)
            back = table.from_custom_mode(custom)
            assert back is mode or (mode is BoardMode.TAKEOFF and back is BoardMode.OFFBOARD), (flavour, mode)
    assert ModeTable(Flavour.PX4).custom_mode(BoardMode.LAND) == 4 << 16 | 6 << 24


def test_ardupilot_flavour_heartbeat_and_guided() -> None:
    async def body(b: BoardBench) -> None:
        hb = await b.gcs.wait_for("HEARTBEAT")
        assert hb.autopilot == D.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 16  # POSHOLD
        ack = b.gcs.wait_for("COMMAND_ACK")
        b.gcs.send(D.MAVLink_set_mode_message(1, D.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9))  # LAND
        assert (await ack).result == D.MAV_RESULT_ACCEPTED and b.board.core.mode is BoardMode.LAND

    bench_run(body, config=AutopilotConfig(flavour=Flavour.ARDUPILOT))


def test_mission_count_zero_and_timesync() -> None:
    async def body(b: BoardBench) -> None:
        count = b.gcs.wait_for("MISSION_COUNT")
        b.gcs.send(D.MAVLink_mission_request_list_message(1, 1, 0))
        got = await count
        assert got.count == 0 and (got.target_system, got.target_component) == (255, D.MAV_COMP_ID_MISSIONPLANNER)
        await b.clock.sleep(2.0)
        sync = b.gcs.wait_for("TIMESYNC")
        b.gcs.send(D.MAVLink_timesync_message(0, 123456789))
        reply = await sync
        assert reply.ts1 == 123456789 and reply.tc1 == pytest.approx(2.0e9, abs=2e6)
        before = len(b.gcs.of("TIMESYNC"))
        b.gcs.send(D.MAVLink_timesync_message(5, 1))  # a reply, not a request: not answered
        await b.clock.sleep(0.2)
        assert len(b.gcs.of("TIMESYNC")) == before

    bench_run(body)


KEY = bytes(range(32))


def _signing(link_id: int) -> SigningPolicy:
    clock = VirtualClock.current()
    return SigningPolicy(KEY, link_id, lambda: int(1e13 + clock.now() * 1e5))


def test_signing_signed_output_and_unsigned_refused() -> None:
    async def main() -> None:
        clock = VirtualClock.current()
        async with BoardBench(clock, signing=_signing(0), gcs_signing=_signing(1)) as b:
            assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
            hb = await b.gcs.wait_for("HEARTBEAT")
            assert hb._header.incompat_flags & D.MAVLINK_IFLAG_SIGNED
        async with BoardBench(clock, name="fb2", signing=_signing(0)) as b:  # the GCS does not sign
            b.gcs.send(D.MAVLink_command_long_message(1, 1, D.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
            await clock.sleep(0.5)
            assert not b.board.core.armed and b.board.codec.counters.unsigned_refused == 1
            assert b.gcs.of("HEARTBEAT") and not b.gcs.of("COMMAND_ACK")

    run_virtual(main())


def test_faults_silence_heartbeat_drop_and_delay() -> None:
    async def body(b: BoardBench) -> None:
        f = b.board.faults
        f.heartbeats_stopped = True
        await b.clock.sleep(3.0)
        assert not b.gcs.of("HEARTBEAT") and b.gcs.of("ATTITUDE")
        f.heartbeats_stopped, f.output_lost = False, True
        t = b.clock.now() + 0.01
        await b.clock.sleep(2.0)
        assert not b.gcs.heard or b.gcs.heard[-1][0] < t
        f.output_lost, f.drop_fraction = False, 0.5
        t = b.clock.now()
        await b.clock.sleep(4.0)
        n = len(b.gcs.of("ATTITUDE", t))
        assert 20 < n < 60 and f.dropped > 20
        f.drop_fraction, f.delay_s = 0.0, 0.25
        t = b.clock.now() + 1.0
        await b.clock.sleep(2.0)
        late = [(at, m.time_boot_ms / 1000.0) for at, m in b.gcs.heard if at > t and m.get_type() == "ATTITUDE"]
        assert late and all(at - stamp == pytest.approx(0.25, abs=0.002) for at, stamp in late)

    bench_run(body)
