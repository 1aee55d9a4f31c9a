"""What the emulated board reports: message builders from the flight state, and the stream-interval table.

Sensor values are the airframe's truth in NED/FRD plus seeded white noise (IMU only; attitude and position are
the board's "estimate", which here is the truth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aet_rt.kinematics.mat3 import Vec3
from aet_rt.sim.flight_board.flight import FlightCore
from aet_rt.sim.flight_board.modes import BoardMode, ModeTable
from aet_rt.sim.ned import body_to_frd, euler_ned, quaternion_ned, world_to_ned
from aet_rt.sim.quadrotor import GRAVITY
from protocols.mavlink import dialect

D: Any = dialect
HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = 47.397742, 8.545594, 488.0  # PX4 SITL's default home (Zurich)
EARTH_RADIUS_M = 6_378_137.0
MAG_NED_GAUSS = np.array([0.21, 0.015, 0.43])  # roughly the field at the home location
IMU_NOISE = {"accel": 0.02, "gyro": 0.002, "mag": 0.002}  # 1σ, SI units / gauss
_NOISE_ACCEL, _NOISE_GYRO, _NOISE_MAG = IMU_NOISE["accel"], IMU_NOISE["gyro"], IMU_NOISE["mag"]
_MAG_ENU = (float(MAG_NED_GAUSS[1]), float(MAG_NED_GAUSS[0]), -float(MAG_NED_GAUSS[2]))
# IMU noise is drawn this many values at a time: the same stream as nine per message (a Generator fills in
# order), without a numpy call per SCALED_IMU (1 kHz). The generator serves nothing else.
_NOISE_BLOCK = 9 * 128

# Default stream intervals (s) a PX4 "onboard" link starts with; None = off until requested.
DEFAULT_INTERVALS: dict[str, float | None] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "ATTITUDE": 0.05,
    "ATTITUDE_QUATERNION": 0.05,
    "LOCAL_POSITION_NED": 0.05,
    "GLOBAL_POSITION_INT": 0.2,
    "HOME_POSITION": 2.0,
    "HIGHRES_IMU": None,
    "SCALED_IMU": None,
    "RAW_IMU": None,
    "BATTERY_STATUS": None,
}

_SENSORS = (
    D.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | D.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | D.MAV_SYS_STATUS_SENSOR_3D_MAG
    | D.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | D.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | D.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | D.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | D.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | D.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | D.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | D.MAV_SYS_STATUS_AHRS
    | D.MAV_SYS_STATUS_SENSOR_BATTERY
    | D.MAV_SYS_STATUS_SENSOR_GPS
    | D.MAV_SYS_STATUS_SENSOR_VISION_POSITION  # the LiDAR-inertial odometry, fused as external vision
    | D.MAV_SYS_STATUS_PREARM_CHECK
)

CAPABILITIES = (
    D.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | D.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | D.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | D.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | D.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | D.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | D.MAV_PROTOCOL_CAPABILITY_MISSION_INT
)
_MANUAL = D.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | D.MAV_MODE_FLAG_STABILIZE_ENABLED
_AUTO = D.MAV_MODE_FLAG_AUTO_ENABLED | D.MAV_MODE_FLAG_STABILIZE_ENABLED | D.MAV_MODE_FLAG_GUIDED_ENABLED
# base_mode flags per mode, as PX4's mavlink module derives them from the navigation state
_MODE_FLAGS: dict[BoardMode, int] = {
    BoardMode.MANUAL: _MANUAL,
    BoardMode.STABILIZED: _MANUAL,
    BoardMode.ALTCTL: _MANUAL,
    BoardMode.POSCTL: _MANUAL | D.MAV_MODE_FLAG_GUIDED_ENABLED,
    BoardMode.OFFBOARD: _AUTO,
    BoardMode.HOLD: _AUTO,
    BoardMode.TAKEOFF: _AUTO,
    BoardMode.LAND: _AUTO,
    BoardMode.RTL: _AUTO,
}
FLIGHT_SW_VERSION = 1 << 24 | 14 << 16 | 0 << 8 | 255  # 1.14.0 official, PX4's encoding


@dataclass(frozen=True, slots=True)
class BoardInfo:
    """Identity the board reports."""

    autopilot: int = D.MAV_AUTOPILOT_PX4
    vehicle_type: int = D.MAV_TYPE_QUADROTOR
    uid: int = 0x4145_5452_5400_0001
    battery_cells: int = 4


class Telemetry:
    """Builds each streamed message from the flight core at time ``now`` (seconds since boot)."""

    def __init__(self, core: FlightCore, modes: ModeTable, info: BoardInfo, rng: np.random.Generator) -> None:
        self.core = core
        self.modes = modes
        self.info = info
        self._rng = rng
        self._noise: list[float] = []
        self._noise_at = 0
        self.origin = core.quad.state.position_m.copy()  # the local NED frame's origin: where the board booted
        self._builders: dict[str, Any] = {}

    def build(self, name: str, now: float) -> Any | None:
        builder = self._builders.get(name)
        if builder is None:
            builder = self._builders[name] = getattr(self, "_" + name.lower(), None)
        return None if builder is None else builder(now)

    def can_build(self, name: str) -> bool:
        return hasattr(self, "_" + name.lower())

    # -- helpers ---------------------------------------------------------------------------------------------

    def _ned(self) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
        s = self.core.quad.state
        return world_to_ned(s.position_m - self.origin), world_to_ned(s.velocity_m_s)

    def _imu(self) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], np.ndarray[Any, Any]]:
        accel, gyro, mag = self._imu_scalar()
        return np.array(accel), np.array(gyro), np.array(mag)

    def _imu_scalar(self) -> tuple[Vec3, Vec3, Vec3]:
        """Accel (m/s², FRD), gyro (rad/s, FRD), mag (gauss, FRD) with noise; scalar (SCALED_IMU runs at 1 kHz)."""
        s = self.core.quad.state
        k = self._noise_at
        if k + 9 > len(self._noise):
            self._noise, k = self._rng.standard_normal(_NOISE_BLOCK).tolist(), 0
        self._noise_at = k + 9
        n = self._noise[k : k + 9]
        ka, kg, km = _NOISE_ACCEL, _NOISE_GYRO, _NOISE_MAG
        fx, fy, fz = s.specific_force_m_s2.tolist()
        wx, wy, wz = s.rates_rad_s.tolist()
        accel = (fx + ka * n[0], -fy + ka * n[1], -fz + ka * n[2])  # FLU → FRD, then noise
        gyro = (wx + kg * n[3], -wy + kg * n[4], -wz + kg * n[5])
        # attitude_to_ned(R)ᵀ·m_NED with R_NED = NED_TO_ENU·R·FRD_TO_FLU: m_NED (n, e, d) is (e, n, −d) in ENU,
        # the body vector is Rᵀ of that, then FLU → FRD
        r = s.attitude.ravel().tolist()
        me, mn, mu = _MAG_ENU
        bx = r[0] * me + r[3] * mn + r[6] * mu
        by = r[1] * me + r[4] * mn + r[7] * mu
        bz = r[2] * me + r[5] * mn + r[8] * mu
        mag = (bx + km * n[6], -by + km * n[7], -bz + km * n[8])
        return accel, gyro, mag

    def _global(self, ned: np.ndarray[Any, Any]) -> tuple[int, int, float]:
        lat = HOME_LAT_DEG + math.degrees(ned[0] / EARTH_RADIUS_M)
        lon = HOME_LON_DEG + math.degrees(ned[1] / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))))
        return round(lat * 1e7), round(lon * 1e7), HOME_ALT_M - float(ned[2])

    # -- messages --------------------------------------------------------------------------------------------

    def _heartbeat(self, now: float) -> Any:
        core = self.core
        base = D.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _MODE_FLAGS[core.mode]
        if core.armed:
            base |= D.MAV_MODE_FLAG_SAFETY_ARMED
        if not core.armed:
            status = D.MAV_STATE_STANDBY
        else:
            status = D.MAV_STATE_CRITICAL if core.failsafe else D.MAV_STATE_ACTIVE  # as PX4 reports a failsafe
        return D.MAVLink_heartbeat_message(
            self.info.vehicle_type, self.info.autopilot, base, self.modes.custom_mode(core.mode), status, 3
        )

    def _sys_status(self, now: float) -> Any:
        b = self.core.battery
        return D.MAVLink_sys_status_message(
            _SENSORS, _SENSORS, _SENSORS, 250, round(b.voltage_v * 1000), round(b.current_a * 100), b.remaining_pct,
            0, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def _extended_sys_state(self, now: float) -> Any:
        core = self.core
        if core.on_ground:
            landed = D.MAV_LANDED_STATE_ON_GROUND
        elif core.mode is BoardMode.TAKEOFF:
            landed = D.MAV_LANDED_STATE_TAKEOFF
        elif core.mode is BoardMode.LAND:
            landed = D.MAV_LANDED_STATE_LANDING
        else:
            landed = D.MAV_LANDED_STATE_IN_AIR
        return D.MAVLink_extended_sys_state_message(D.MAV_VTOL_STATE_MC, landed)

    def _attitude(self, now: float) -> Any:
        s = self.core.quad.state
        roll, pitch, yaw = euler_ned(s.attitude)
        p, q, r = body_to_frd(s.rates_rad_s)
        return D.MAVLink_attitude_message(_ms(now), roll, pitch, yaw, p, q, r)

    def _attitude_quaternion(self, now: float) -> Any:
        s = self.core.quad.state
        q = quaternion_ned(s.attitude)
        p, qr, r = body_to_frd(s.rates_rad_s)
        return D.MAVLink_attitude_quaternion_message(_ms(now), *q, p, qr, r, [0.0, 0.0, 0.0, 0.0])

    def _local_position_ned(self, now: float) -> Any:
        pos, vel = self._ned()
        return D.MAVLink_local_position_ned_message(_ms(now), *pos, *vel)

    def _global_position_int(self, now: float) -> Any:
        pos, vel = self._ned()
        lat, lon, alt = self._global(pos)
        _, _, yaw = euler_ned(self.core.quad.state.attitude)
        hdg = round(math.degrees(yaw) % 360.0 * 100) % 36000
        rel = -(pos[2] - world_to_ned(self.core.home - self.origin)[2])
        return D.MAVLink_global_position_int_message(
            _ms(now), lat, lon, round(alt * 1000), round(rel * 1000), *(round(v * 100) for v in vel), hdg
        )

    def _home_position(self, now: float) -> Any:
        home = world_to_ned(self.core.home - self.origin)
        lat, lon, alt = self._global(home)
        return D.MAVLink_home_position_message(
            lat, lon, round(alt * 1000), *home, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, _us(now)
        )

    def _highres_imu(self, now: float) -> Any:
        accel, gyro, mag = self._imu()
        pressure_alt = HOME_ALT_M - float(self._ned()[0][2])
        pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * pressure_alt) ** 5.25588
        return D.MAVLink_highres_imu_message(
            _us(now), *accel, *gyro, *mag, pressure_hpa, 0.0, pressure_alt, 35.0, 0x1FFF, 0
        )

    def _scaled_imu(self, now: float) -> Any:
        (ax, ay, az), (gx, gy, gz), (mx, my, mz) = self._imu_scalar()
        k = 1000.0 / GRAVITY
        return D.MAVLink_scaled_imu_message(  # round(): half to even, as numpy's round was
            (round(now * 1e6) // 1000) & 0xFFFFFFFF,  # _ms(now) without the call: SCALED_IMU streams at 1 kHz
            round(ax * k), round(ay * k), round(az * k), round(gx * 1000.0), round(gy * 1000.0), round(gz * 1000.0),
            round(mx * 1000.0), round(my * 1000.0), round(mz * 1000.0), 3500,
        )  # fmt: skip

    def _raw_imu(self, now: float) -> Any:
        # ICM-20602-like scaling: ±16 g at 2048 LSB/g, ±2000 °/s at 16.4 LSB/(°/s), 1 mgauss per LSB.
        accel, gyro, mag = self._imu()
        a = np.clip(np.round(accel / GRAVITY * 2048.0), -32768, 32767).astype(int)
        g = np.clip(np.round(np.degrees(gyro) * 16.4), -32768, 32767).astype(int)
        m = np.clip(np.round(mag * 1000.0), -32768, 32767).astype(int)
        return D.MAVLink_raw_imu_message(_us(now), *map(int, a), *map(int, g), *map(int, m), 0, 3500)

    def _battery_status(self, now: float) -> Any:
        b = self.core.battery
        cells = [b.cell_mv] * b.cells + [65535] * (10 - b.cells)
        return D.MAVLink_battery_status_message(
            0, D.MAV_BATTERY_FUNCTION_ALL, D.MAV_BATTERY_TYPE_LIPO, 2500, cells, round(b.current_a * 100), -1, -1,
            b.remaining_pct,
        )

    def _autopilot_version(self, now: float) -> Any:
        return D.MAVLink_autopilot_version_message(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x0011, self.info.uid
        )


def _ms(now: float) -> int:
    return (round(now * 1e6) // 1000) & 0xFFFFFFFF


def _us(now: float) -> int:
    return round(now * 1e6)
