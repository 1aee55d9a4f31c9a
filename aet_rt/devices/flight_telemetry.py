"""Flight-board telemetry → aet-rt records, in SI units and the aet-rt frames (world ENU, body FLU).

Pure functions of one decoded pymavlink message each; the link stamps and publishes them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

from aet_rt.devices.flight_modes import MAV_MODE_FLAG_SAFETY_ARMED, mode_name
from aet_rt.devices.frames import (
    FloatArray,
    euler_ned_to_quaternion_enu_flu,
    frd_to_flu,
    ned_to_enu,
    quaternion_ned_frd_to_enu_flu,
)
from aet_rt.state import ImuSample, UavAttitude, frozen_floats
from protocols.records import record_maker

STANDARD_GRAVITY = 9.80665
MG_TO_M_S2 = STANDARD_GRAVITY * 1e-3
MRAD_TO_RAD = 1e-3
UINT16_UNKNOWN = 0xFFFF
_imu_sample = record_maker(ImuSample)


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class BoardHeartbeat:
    """The board's last HEARTBEAT, decoded."""

    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    mavlink_version: int

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        return mode_name(self.autopilot, self.base_mode, self.custom_mode)


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """The board's own local position estimate (LOCAL_POSITION_NED), in ENU."""

    position_m: FloatArray
    velocity_m_s: FloatArray
    time_boot_s: float


@dataclass(frozen=True, slots=True)
class Battery:
    """SYS_STATUS battery fields; NaN where the board says unknown."""

    voltage_v: float
    current_a: float
    remaining: float  # fraction 0..1
    sensors_health: int
    load: float  # fraction of the main loop time


def heartbeat(msg: Any) -> BoardHeartbeat:
    return BoardHeartbeat(int(msg.type), int(msg.autopilot), int(msg.base_mode), int(msg.custom_mode),
                          int(msg.system_status), int(msg.mavlink_version))


def _finite_quaternion(q: Any) -> bool:
    return all(math.isfinite(float(c)) for c in q) and sum(float(c) ** 2 for c in q) > 1e-6


def attitude_from_quaternion(msg: Any) -> UavAttitude | None:
    """ATTITUDE_QUATERNION → UavAttitude; None if the quaternion is not a rotation."""
    q = (msg.q1, msg.q2, msg.q3, msg.q4)
    if not _finite_quaternion(q):
        return None
    rates = frd_to_flu((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
    return UavAttitude(quaternion_ned_frd_to_enu_flu(q), rates)


def attitude_from_euler(msg: Any) -> UavAttitude | None:
    """ATTITUDE → UavAttitude; None if an angle is not finite."""
    angles = (msg.roll, msg.pitch, msg.yaw)
    if not all(math.isfinite(float(a)) for a in angles):
        return None
    rates = frd_to_flu((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
    return UavAttitude(euler_ned_to_quaternion_enu_flu(*angles), rates)


def imu_from_scaled(msg: Any) -> ImuSample:
    """SCALED_IMU(2/3) or RAW_IMU (ArduPilot fills RAW_IMU in the same mG / mrad/s units) → FLU, SI."""
    # 1 kHz: scalar arithmetic, FRD → FLU by negating y and z (the same IEEE products as the array form)
    # pymavlink decodes the six fields as ints: the products are finite floats, packed straight into the frozen
    # arrays the record keeps (the class would copy arrays built here once more)
    mg, mrad = MG_TO_M_S2, MRAD_TO_RAD
    accel = frozen_floats((msg.xacc * mg, -(msg.yacc * mg), -(msg.zacc * mg)), (3,))
    gyro = frozen_floats((msg.xgyro * mrad, -(msg.ygyro * mrad), -(msg.zgyro * mrad)), (3,))
    return _imu_sample(accel, gyro)


def imu_from_highres(msg: Any) -> ImuSample:
    """HIGHRES_IMU (already m/s², rad/s) → FLU."""
    return ImuSample(frd_to_flu((msg.xacc, msg.yacc, msg.zacc)), frd_to_flu((msg.xgyro, msg.ygyro, msg.zgyro)))


IMU_MESSAGES = {
    "SCALED_IMU": imu_from_scaled,
    "SCALED_IMU2": imu_from_scaled,
    "SCALED_IMU3": imu_from_scaled,
    "RAW_IMU": imu_from_scaled,
    "HIGHRES_IMU": imu_from_highres,
}


def local_position(msg: Any) -> LocalPosition:
    return LocalPosition(ned_to_enu((msg.x, msg.y, msg.z)), ned_to_enu((msg.vx, msg.vy, msg.vz)),
                         msg.time_boot_ms * 1e-3)


def battery(msg: Any) -> Battery:
    voltage = math.nan if msg.voltage_battery == UINT16_UNKNOWN else msg.voltage_battery * 1e-3
    current = math.nan if msg.current_battery < 0 else msg.current_battery * 1e-2
    remaining = math.nan if msg.battery_remaining < 0 else msg.battery_remaining * 1e-2
    return Battery(voltage, current, remaining, int(msg.onboard_control_sensors_health), msg.load * 1e-3)


def landed_state(msg: Any) -> LandedState:
    value = int(msg.landed_state)
    return LandedState(value) if value in LandedState._value2member_map_ else LandedState.UNDEFINED
