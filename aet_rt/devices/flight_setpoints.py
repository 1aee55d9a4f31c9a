"""Setpoint messages to the flight board, built from aet-rt values (world ENU, body FLU) and a stream-rate check.

SET_ATTITUDE_TARGET type_mask (MAVLink ATTITUDE_TARGET_TYPEMASK): 1/2/4 ignore body roll/pitch/yaw rate,
64 ignore thrust, 128 ignore attitude. SET_POSITION_TARGET_LOCAL_NED (POSITION_TARGET_TYPEMASK): 1/2/4 position,
8/16/32 velocity, 64/128/256 acceleration, 1024 yaw, 2048 yaw rate; frame MAV_FRAME_LOCAL_NED.
PX4 leaves OFFBOARD (or refuses to enter it) unless setpoints stream faster than 2 Hz.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

from aet_rt.devices.frames import enu_to_ned, flu_to_frd, quaternion_enu_flu_to_ned_frd, yaw_enu_to_ned
from protocols.mavlink import message_class

ATT_IGNORE_ROLL_RATE = 1
ATT_IGNORE_PITCH_RATE = 2
ATT_IGNORE_YAW_RATE = 4
ATT_IGNORE_THRUST = 64
ATT_IGNORE_ATTITUDE = 128
POS_IGNORE_POSITION = 0x7
POS_IGNORE_VELOCITY = 0x38
POS_IGNORE_ACCELERATION = 0x1C0
POS_IGNORE_YAW = 0x400
POS_IGNORE_YAW_RATE = 0x800
MAV_FRAME_LOCAL_NED = 1
OFFBOARD_MIN_RATE_HZ = 2.0
"""PX4: a setpoint stream must exceed this before and during OFFBOARD."""
# The classes themselves, not build_message: these are built at the control rate and every field is given here.
_SET_ATTITUDE_TARGET = message_class("SET_ATTITUDE_TARGET")
_SET_POSITION_TARGET = message_class("SET_POSITION_TARGET_LOCAL_NED")


class SetpointError(ValueError):
    """A setpoint value that cannot be sent; ``field`` names it."""

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        super().__init__(f"setpoint {field}={value!r}: {reason}")


def _finite(field: str, values: Sequence[float], n: int) -> list[float]:
    out = [float(v) for v in values]
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise SetpointError(field, list(values), f"needs {n} finite numbers")
    return out


def attitude_target(
    target: tuple[int, int],
    time_boot_ms: int,
    quaternion: Sequence[float] | None,
    body_rates: Sequence[float] | None,
    thrust: float | None,
) -> Any:
    """SET_ATTITUDE_TARGET from an FLU→ENU quaternion (w, x, y, z), FLU body rates (rad/s), thrust 0..1.

    ``None`` leaves that part to the board (its type_mask bits are set).
    """
    mask = 0
    q = [1.0, 0.0, 0.0, 0.0]
    if quaternion is None:
        mask |= ATT_IGNORE_ATTITUDE
    else:
        try:
            q = [float(c) for c in quaternion_enu_flu_to_ned_frd(_finite("quaternion", quaternion, 4))]
        except ValueError as exc:
            raise SetpointError("quaternion", list(quaternion), str(exc)) from None
    rates = [0.0, 0.0, 0.0]
    if body_rates is None:
        mask |= ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE
    else:
        rates = [float(r) for r in flu_to_frd(_finite("body_rates", body_rates, 3))]
    if thrust is None:
        mask |= ATT_IGNORE_THRUST
        thrust = 0.0
    elif not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
        raise SetpointError("thrust", thrust, "must be within 0..1")
    return _SET_ATTITUDE_TARGET(
        time_boot_ms=time_boot_ms & 0xFFFFFFFF, target_system=target[0],
        target_component=target[1], type_mask=mask, q=q, body_roll_rate=rates[0], body_pitch_rate=rates[1],
        body_yaw_rate=rates[2], thrust=float(thrust),
    )


def position_target(
    target: tuple[int, int],
    time_boot_ms: int,
    position: Sequence[float] | None = None,
    velocity: Sequence[float] | None = None,
    acceleration: Sequence[float] | None = None,
    yaw: float | None = None,
    yaw_rate: float | None = None,
) -> Any:
    """SET_POSITION_TARGET_LOCAL_NED from world-ENU position (m), velocity (m/s), acceleration (m/s²) and ENU
    yaw (rad, counter-clockwise from east) / yaw rate (rad/s, about up)."""
    mask = 0
    vectors: list[list[float]] = []
    for name, value, bits in (("position", position, POS_IGNORE_POSITION), ("velocity", velocity,
                              POS_IGNORE_VELOCITY), ("acceleration", acceleration, POS_IGNORE_ACCELERATION)):
        if value is None:
            mask |= bits
            vectors.append([0.0, 0.0, 0.0])
        else:
            vectors.append([float(c) for c in enu_to_ned(_finite(name, value, 3))])
    yaw_ned = 0.0
    if yaw is None:
        mask |= POS_IGNORE_YAW
    else:
        yaw_ned = yaw_enu_to_ned(_finite("yaw", [yaw], 1)[0])
    rate_ned = 0.0
    if yaw_rate is None:
        mask |= POS_IGNORE_YAW_RATE
    else:
        rate_ned = -_finite("yaw_rate", [yaw_rate], 1)[0]
    (x, y, z), (vx, vy, vz), (ax, ay, az) = vectors
    return _SET_POSITION_TARGET(
        time_boot_ms=time_boot_ms & 0xFFFFFFFF, target_system=target[0],
        target_component=target[1], coordinate_frame=MAV_FRAME_LOCAL_NED, type_mask=mask,
        x=x, y=y, z=z, vx=vx, vy=vy, vz=vz, afx=ax, afy=ay, afz=az, yaw=yaw_ned, yaw_rate=rate_ned,
    )


class SetpointStream:
    """Send times of the last second of setpoints, to tell whether the stream satisfies PX4's > 2 Hz."""

    WINDOW_S = 1.0

    def __init__(self) -> None:
        self._times: deque[float] = deque()
        self.sent = 0

    def record(self, now: float) -> None:
        self._times.append(now)
        self.sent += 1
        self._trim(now)

    def rate_hz(self, now: float) -> float:
        self._trim(now)
        return len(self._times) / self.WINDOW_S

    def streaming(self, now: float) -> bool:
        return self.rate_hz(now) > OFFBOARD_MIN_RATE_HZ

    def _trim(self, now: float) -> None:
        while self._times and self._times[0] <= now - self.WINDOW_S:
            self._times.popleft()
