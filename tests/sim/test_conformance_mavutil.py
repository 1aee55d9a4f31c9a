"""Conformance: pymavlink's ``mavutil`` as a ground station over UDP against the emulator on a UdpLink.

Real time and real sockets on 127.0.0.1; the emulator serves from its own event loop in a background thread.
No timing asserts: every wait is a generous timeout on an expected message.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from aet_rt.sim.flight_board.params import PX4_PARAMS
from tests.external import require_module
from tests.sim.flight_board_rig import ServedBoard

mavutil = require_module("pymavlink.mavutil")
WAIT_S = 10.0


@pytest.fixture
def gcs(monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    previous = mavutil.current_dialect
    monkeypatch.setenv("MAVLINK20", "1")
    mavutil.set_dialect("common")
    with ServedBoard() as served:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{served.port}", source_system=255, source_component=190)
        try:
            yield conn
        finally:
            conn.close()
    monkeypatch.delenv("MAVLINK20")
    mavutil.set_dialect(previous)


def _heartbeat(conn: Any) -> Any:
    """Announce ourselves (the board learns its peer from our first datagram) until its heartbeat arrives."""
    for _ in range(int(WAIT_S)):
        conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = conn.wait_heartbeat(timeout=1.0)
        if hb is not None:
            return hb
    raise AssertionError("no HEARTBEAT from the emulator")


def _ack(conn: Any, command: int) -> int:
    condition = f"COMMAND_ACK.command=={command}"
    ack = conn.recv_match(type="COMMAND_ACK", condition=condition, blocking=True, timeout=WAIT_S)
    assert ack is not None, f"no COMMAND_ACK for {command}"
    return int(ack.result)


def _heartbeat_where(conn: Any, armed: bool) -> Any:
    flag = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    for _ in range(int(WAIT_S) + 2):
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
        if hb is not None and bool(hb.base_mode & flag) == armed:
            return hb
    raise AssertionError(f"no HEARTBEAT with armed={armed}")


def test_mavutil_heartbeat_params_arm_modes_intervals(gcs: Any) -> None:
    m = mavutil.mavlink
    hb = _heartbeat(gcs)
    assert (hb.type, hb.autopilot) == (m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4)
    assert (gcs.target_system, hb.get_srcComponent()) == (1, 1)  # mavutil then addresses component 0 (all)
    assert gcs.WIRE_PROTOCOL_VERSION == "2.0"
    assert gcs.flightmode == "POSCTL"  # mavutil's own PX4 custom-mode decoding

    gcs.param_fetch_all()
    seen: dict[int, str] = {}
    count = None
    while count is None or len(seen) < count:
        pv = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=WAIT_S)
        assert pv is not None, f"parameter list stalled at {len(seen)}/{count}"
        seen[pv.param_index], count = pv.param_id, pv.param_count
    assert count == len(PX4_PARAMS) and sorted(seen) == list(range(count))
    assert gcs.params["COM_OF_LOSS_T"] == pytest.approx(1.0)

    gcs.param_set_send("MIS_TAKEOFF_ALT", 3.5)
    echo = gcs.recv_match(type="PARAM_VALUE", condition="PARAM_VALUE.param_id=='MIS_TAKEOFF_ALT'", blocking=True,
                          timeout=WAIT_S)  # fmt: skip
    assert echo is not None and echo.param_value == pytest.approx(3.5)

    gcs.arducopter_arm()
    assert _ack(gcs, m.MAV_CMD_COMPONENT_ARM_DISARM) == m.MAV_RESULT_ACCEPTED
    assert _heartbeat_where(gcs, armed=True).system_status == m.MAV_STATE_ACTIVE
    gcs.arducopter_disarm()
    assert _ack(gcs, m.MAV_CMD_COMPONENT_ARM_DISARM) == m.MAV_RESULT_ACCEPTED
    _heartbeat_where(gcs, armed=False)

    gcs.set_mode("LAND")
    assert _ack(gcs, m.MAV_CMD_DO_SET_MODE) == m.MAV_RESULT_ACCEPTED
    gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=WAIT_S)
    gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=WAIT_S)
    assert gcs.flightmode == "LAND"
    gcs.arducopter_arm()
    assert _ack(gcs, m.MAV_CMD_COMPONENT_ARM_DISARM) == m.MAV_RESULT_DENIED
    gcs.set_mode("OFFBOARD")  # no set-points streamed
    assert _ack(gcs, m.MAV_CMD_DO_SET_MODE) == m.MAV_RESULT_TEMPORARILY_REJECTED

    assert gcs.recv_match(type="HIGHRES_IMU", blocking=True, timeout=0.5) is None  # off by default
    gcs.mav.command_long_send(1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, m.MAVLINK_MSG_ID_HIGHRES_IMU, 20000, 0, 0, 0,
                              0, 0)  # fmt: skip
    assert _ack(gcs, m.MAV_CMD_SET_MESSAGE_INTERVAL) == m.MAV_RESULT_ACCEPTED
    imu = gcs.recv_match(type="HIGHRES_IMU", blocking=True, timeout=WAIT_S)
    assert imu is not None and imu.zacc == pytest.approx(-9.81, abs=0.2)
    gcs.mav.command_long_send(1, 1, m.MAV_CMD_GET_MESSAGE_INTERVAL, 0, m.MAVLINK_MSG_ID_HIGHRES_IMU, 0, 0, 0, 0, 0, 0)
    interval = gcs.recv_match(type="MESSAGE_INTERVAL", blocking=True, timeout=WAIT_S)
    assert interval is not None and interval.interval_us == 20000


def test_mavutil_version_mission_timesync(gcs: Any) -> None:
    m = mavutil.mavlink
    _heartbeat(gcs)
    gcs.mav.command_long_send(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    assert _ack(gcs, m.MAV_CMD_REQUEST_MESSAGE) == m.MAV_RESULT_ACCEPTED
    version = gcs.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=WAIT_S)
    assert version is not None and version.capabilities & m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    gcs.waypoint_request_list_send()
    count = gcs.recv_match(type="MISSION_COUNT", blocking=True, timeout=WAIT_S)
    assert count is not None and count.count == 0
    gcs.mav.timesync_send(0, 42)
    sync = gcs.recv_match(type="TIMESYNC", blocking=True, timeout=WAIT_S)
    assert sync is not None and sync.ts1 == 42 and sync.tc1 > 0
    gcs.mav.command_long_send(1, 1, m.MAV_CMD_DO_SET_SERVO, 0, 1, 1500, 0, 0, 0, 0, 0)
    assert _ack(gcs, m.MAV_CMD_DO_SET_SERVO) == m.MAV_RESULT_UNSUPPORTED
    for name in ("SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
                 "HOME_POSITION"):  # fmt: skip
        assert gcs.recv_match(type=name, blocking=True, timeout=WAIT_S) is not None, name
