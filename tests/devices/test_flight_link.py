"""FlightLink against the fake autopilot on the virtual loop: heartbeats, link loss, intervals, telemetry, setpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import all as mavlink

from aet_rt.devices.flight_commands import MAV_CMD_SET_MESSAGE_INTERVAL, CommandOutcome, MavResult
from aet_rt.devices.flight_modes import FlightMode, custom_mode_value
from aet_rt.devices.flight_telemetry import LandedState
from aet_rt.runtime.testing import VirtualClock, virtual_test
from aet_rt.state import DeviceState, Fields
from tests.devices.fake_autopilot import ARDUPILOT, flight_rig

S = math.sqrt(0.5)


@virtual_test
async def test_board_heartbeat_tracked_and_ours_sent(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        rig.fake.armed = True
        rig.fake.custom_mode = custom_mode_value(FlightMode.OFFBOARD, mavlink.MAV_AUTOPILOT_PX4)
        await clock.sleep(3.5)
        status = rig.store.get(Fields.FLIGHT_BOARD)
        assert status.valid and status.value.armed and status.value.mode == "OFFBOARD"
        assert status.value.heartbeat_age(clock.now()) <= 1.0
        assert rig.link.board is not None and rig.link.board.mav_type == mavlink.MAV_TYPE_QUADROTOR
        assert rig.store.get(Fields.health("flight_board")).value.state is DeviceState.OK
        ours = rig.fake.received_of("HEARTBEAT")
        assert len(ours) in (3, 4)
        assert {(m.type, m.get_srcComponent()) for m in ours} == {(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, 191)}


@virtual_test
async def test_link_loss_detected_within_the_timeout_and_recovery(clock: VirtualClock) -> None:
    async with flight_rig(heartbeat_timeout_s=1.5) as rig:
        await clock.sleep(2.2)
        health = Fields.health("flight_board")
        assert rig.store.get(health).value.state is DeviceState.OK
        rig.fake.knobs.silent = True  # last heartbeat was at t = 2.0
        silent_at = clock.now()
        while rig.store.get(health).value.state is not DeviceState.FAILED:
            await clock.sleep(0.01)
            assert clock.now() - silent_at < 2.0
        detected = clock.now()
        assert 2.0 + 1.5 < detected <= 2.0 + 1.5 + 0.11  # timeout plus at most one watchdog period
        assert not rig.store.get(Fields.FLIGHT_BOARD).valid
        assert rig.store.get(health).value.counters["heartbeat_losses"] == 1
        rig.fake.knobs.silent = False
        await clock.sleep(1.1)
        h = rig.store.get(health).value
        assert h.state in (DeviceState.OK, DeviceState.DEGRADED)  # DEGRADED: the silent gap shows as lost seq
        assert h.counters["heartbeat_recoveries"] == 1
        assert rig.store.get(Fields.FLIGHT_BOARD).valid


@virtual_test
async def test_absent_until_the_first_heartbeat(clock: VirtualClock) -> None:
    async with flight_rig(rates={}) as rig:
        await clock.sleep(2.0)
        assert rig.store.get(Fields.health("flight_board")).value.state is DeviceState.ABSENT


@virtual_test
async def test_message_intervals_requested_acked_and_applied(clock: VirtualClock) -> None:
    intervals = {"ATTITUDE_QUATERNION": 50.0, "SCALED_IMU": 100.0}
    async with flight_rig(message_intervals=intervals) as rig:
        await clock.sleep(2.0)
        assert {k: r.outcome for k, r in rig.link.interval_results.items()} == {
            "ATTITUDE_QUATERNION": CommandOutcome.ACCEPTED, "SCALED_IMU": CommandOutcome.ACCEPTED}
        sent = [m for m in rig.fake.received_of("COMMAND_LONG") if m.command == MAV_CMD_SET_MESSAGE_INTERVAL]
        assert sorted((int(m.param1), m.param2) for m in sent) == sorted(
            [(mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 20_000.0), (mavlink.MAVLINK_MSG_ID_SCALED_IMU, 10_000.0)])
        assert rig.fake.rates["SCALED_IMU"] == pytest.approx(100.0)
        n0 = rig.fake.sent.get("SCALED_IMU", 0)
        await clock.sleep(1.0)
        assert rig.fake.sent["SCALED_IMU"] - n0 in (100, 101)


@virtual_test
async def test_message_interval_refused_is_reported_and_dropped_acks_retried(clock: VirtualClock) -> None:
    async with flight_rig(message_intervals={"HIGHRES_IMU": 1000.0, "SYS_STATUS": 2.0}) as rig:
        rig.fake.knobs.drop_first[MAV_CMD_SET_MESSAGE_INTERVAL] = 2
        await clock.sleep(1.5)
        results = rig.link.interval_results
        assert results["HIGHRES_IMU"].accepted and results["HIGHRES_IMU"].attempts == 3
        confirmations = [m.confirmation for m in rig.fake.received_of("COMMAND_LONG") if m.param1 == 105]
        assert confirmations == [0, 1, 2]
        assert rig.link.health.counters()["ack_timeouts"] == 2
    async with flight_rig(message_intervals={"HIGHRES_IMU": 1000.0}) as rig:
        rig.fake.knobs.refuse[MAV_CMD_SET_MESSAGE_INTERVAL] = mavlink.MAV_RESULT_DENIED
        await clock.sleep(1.5)
        result = rig.link.interval_results["HIGHRES_IMU"]
        assert result.outcome is CommandOutcome.REFUSED and result.result is MavResult.DENIED
        health = rig.store.get(Fields.health("flight_board")).value
        assert health.counters["interval_refused"] == 1 and "HIGHRES_IMU" in (health.last_error or "")


@virtual_test
async def test_intervals_requested_again_after_the_board_comes_back(clock: VirtualClock) -> None:
    async with flight_rig(message_intervals={"SYS_STATUS": 2.0}) as rig:
        await clock.sleep(1.5)
        rig.fake.knobs.silent = True
        await clock.sleep(3.0)
        rig.fake.knobs.silent = False
        await clock.sleep(2.0)
        sent = [m for m in rig.fake.received_of("COMMAND_LONG") if m.command == MAV_CMD_SET_MESSAGE_INTERVAL]
        assert len(sent) >= 2


@virtual_test
async def test_telemetry_converted_into_the_state(clock: VirtualClock) -> None:
    rates = {"HEARTBEAT": 1.0, "ATTITUDE_QUATERNION": 50.0, "SCALED_IMU": 100.0, "LOCAL_POSITION_NED": 10.0,
             "SYS_STATUS": 2.0, "EXTENDED_SYS_STATE": 2.0}
    async with flight_rig(rates=rates, message_intervals={"SCALED_IMU": 100.0}) as rig:
        t = rig.fake.telemetry
        t.q_ned = (S, 0.0, 0.0, S)  # level, nose east
        t.rates_frd = (0.1, 0.2, 0.3)
        t.accel_mg = (100, -200, -1000)
        t.gyro_mrad_s = (10, 20, -30)
        t.position_ned = (1.0, 2.0, -3.0)
        t.velocity_ned = (0.5, -0.5, -1.0)
        t.landed_state = mavlink.MAV_LANDED_STATE_IN_AIR
        await clock.sleep(1.2)
        att = rig.store.get(Fields.UAV_ATTITUDE)
        assert att.valid and clock.now() - att.stamp <= 0.02
        np.testing.assert_allclose(att.value.quaternion, [1.0, 0.0, 0.0, 0.0], atol=1e-6)
        np.testing.assert_allclose(att.value.body_rates_rad_s, [0.1, -0.2, -0.3], rtol=1e-6)
        imu = rig.store.get(Fields.UAV_IMU).value
        np.testing.assert_allclose(imu.accel_m_s2, [0.980665, 1.96133, 9.80665], rtol=1e-9)
        np.testing.assert_allclose(imu.gyro_rad_s, [0.010, -0.020, 0.030], rtol=1e-9)
        pos = rig.link.local_position.value
        assert pos is not None
        np.testing.assert_allclose(pos.position_m, [2.0, 1.0, 3.0])
        np.testing.assert_allclose(pos.velocity_m_s, [-0.5, 0.5, 1.0])
        battery = rig.link.battery.value
        assert battery is not None
        assert battery.voltage_v == pytest.approx(16.2) and battery.current_a == pytest.approx(12.5)
        assert battery.remaining == pytest.approx(0.87)
        assert rig.link.landed_state.value is LandedState.IN_AIR


@virtual_test
async def test_attitude_euler_used_when_no_quaternion_and_highres_imu(clock: VirtualClock) -> None:
    rates = {"HEARTBEAT": 1.0, "ATTITUDE": 20.0, "HIGHRES_IMU": 100.0}
    async with flight_rig(rates=rates, message_intervals={"HIGHRES_IMU": 100.0}) as rig:
        rig.fake.telemetry.euler_ned = (0.0, 0.0, math.pi / 2)  # nose east
        rig.fake.telemetry.highres_accel = (0.0, 0.5, -9.8)
        await clock.sleep(0.5)
        np.testing.assert_allclose(rig.store.get(Fields.UAV_ATTITUDE).value.quaternion, [1, 0, 0, 0], atol=1e-6)
        np.testing.assert_allclose(rig.store.get(Fields.UAV_IMU).value.accel_m_s2, [0.0, -0.5, 9.8], rtol=1e-6)


@virtual_test
async def test_imu_messages_not_configured_are_ignored(clock: VirtualClock) -> None:
    rates = {"HEARTBEAT": 1.0, "RAW_IMU": 50.0, "SCALED_IMU": 50.0}
    async with flight_rig(rates=rates, message_intervals={"RAW_IMU": 50.0}) as rig:
        rig.fake.telemetry.accel_mg = (0, 0, -1000)
        await clock.sleep(0.5)
        assert rig.store.get(Fields.UAV_IMU).valid
        assert "SCALED_IMU" not in rig.link._handlers


@virtual_test
async def test_attitude_setpoint_bytes_decode_to_the_sent_values(clock: VirtualClock) -> None:
    async with flight_rig() as rig:
        await clock.sleep(0.1)
        assert rig.link.send_attitude_target([1.0, 0.0, 0.0, 0.0], [0.1, 0.2, 0.3], 0.62)  # FLU, nose east
        assert rig.link.send_attitude_target(None, [0.0, 0.0, 0.5], None)
        await clock.sleep(0.05)
        first, second = rig.fake.received_of("SET_ATTITUDE_TARGET")
        assert (first.target_system, first.target_component, first.type_mask) == (1, 1, 0)
        np.testing.assert_allclose(first.q, [S, 0.0, 0.0, S], atol=1e-6)  # NED: yaw +90°
        np.testing.assert_allclose([first.body_roll_rate, first.body_pitch_rate, first.body_yaw_rate],
                                   [0.1, -0.2, -0.3], rtol=1e-6)
        assert first.thrust == pytest.approx(0.62)
        assert second.type_mask == 128 | 64
        assert second.body_yaw_rate == pytest.approx(-0.5)


@virtual_test
async def test_position_setpoint_bytes_decode_to_the_sent_values(clock: VirtualClock) -> None:
    async with flight_rig(setpoint_message="SET_POSITION_TARGET_LOCAL_NED") as rig:
        await clock.sleep(0.1)
        rig.link.send_position_target(position=[1.0, 2.0, 3.0], yaw=0.0)  # ENU: 3 m up, nose east
        rig.link.send_position_target(velocity=[0.0, 1.0, 0.0], yaw_rate=0.2)
        await clock.sleep(0.05)
        a, b = rig.fake.received_of("SET_POSITION_TARGET_LOCAL_NED")
        assert a.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
        assert (a.x, a.y, a.z) == pytest.approx((2.0, 1.0, -3.0))
        assert a.yaw == pytest.approx(math.pi / 2)
        assert a.type_mask == 0x38 | 0x1C0 | 0x800
        assert (b.vx, b.vy, b.vz) == pytest.approx((1.0, 0.0, 0.0))
        assert b.yaw_rate == pytest.approx(-0.2)
        assert b.type_mask == 0x7 | 0x1C0 | 0x400


@virtual_test
async def test_setpoint_stream_rate_and_bad_values(clock: VirtualClock) -> None:
    from aet_rt.devices.flight_setpoints import SetpointError

    async with flight_rig() as rig:
        await clock.sleep(0.1)
        for _ in range(10):
            rig.link.send_attitude_target([1.0, 0.0, 0.0, 0.0], None, 0.5)
            await clock.sleep(0.2)
        assert rig.link.setpoints.streaming(clock.now())
        assert rig.link.setpoints.rate_hz(clock.now()) == pytest.approx(5.0)
        await clock.sleep(1.0)
        assert not rig.link.setpoints.streaming(clock.now())
        with pytest.raises(SetpointError, match="thrust"):
            rig.link.send_attitude_target([1.0, 0.0, 0.0, 0.0], None, 1.5)
        with pytest.raises(SetpointError, match="quaternion"):
            rig.link.send_attitude_target([0.0, 0.0, 0.0, 0.0], None, 0.5)
        with pytest.raises(SetpointError, match="position"):
            rig.link.send_position_target(position=[math.nan, 0.0, 0.0])


@virtual_test
async def test_ardupilot_heartbeat_names_its_mode(clock: VirtualClock) -> None:
    async with flight_rig(autopilot=ARDUPILOT) as rig:
        rig.fake.custom_mode = 4
        await clock.sleep(1.1)
        assert rig.store.get(Fields.FLIGHT_BOARD).value.mode == "GUIDED"
