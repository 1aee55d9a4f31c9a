"""Offboard set-points as the board holds them (world ENU / body FLU), decoded from MAVLink's NED/FRD messages."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aet_rt.sim.ned import FloatArray, attitude_from_quaternion_ned, frd_to_body, ned_to_world, yaw_ned_to_world

MAV_FRAME_LOCAL_NED = 1

# SET_ATTITUDE_TARGET type_mask (ATTITUDE_TARGET_TYPEMASK)
ATT_IGNORE_ROLL_RATE = 1
ATT_IGNORE_PITCH_RATE = 2
ATT_IGNORE_YAW_RATE = 4
ATT_IGNORE_THRUST = 64
ATT_IGNORE_ATTITUDE = 128

# SET_POSITION_TARGET_LOCAL_NED type_mask (POSITION_TARGET_TYPEMASK)
POS_IGNORE_POSITION = 1 | 2 | 4
POS_IGNORE_VELOCITY = 8 | 16 | 32
POS_IGNORE_ACCEL = 64 | 128 | 256
POS_FORCE = 512
POS_IGNORE_YAW = 1024
POS_IGNORE_YAW_RATE = 2048


class SetpointError(ValueError):
    """A set-point message the board ignores (unsupported frame, no direction, not finite)."""


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """Attitude R_I^V and/or body rates (FLU, rad/s; None per ignored axis → 0) and collective thrust 0..1."""

    attitude: FloatArray | None
    body_rates: FloatArray | None
    thrust: float | None


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """World position/velocity/acceleration (ENU) and heading (rad, CCW from east); None where ignored."""

    position: FloatArray | None
    velocity: FloatArray | None
    acceleration: FloatArray | None
    yaw: float | None
    yaw_rate: float | None


Setpoint = AttitudeTarget | PositionTarget


def _finite(values: tuple[float, ...], what: str) -> tuple[float, ...]:
    if not all(math.isfinite(v) for v in values):
        raise SetpointError(f"{what} not finite: {values}")
    return values


def attitude_target(msg: Any) -> AttitudeTarget:
    """Decode SET_ATTITUDE_TARGET (q NED/FRD w-first, body rates FRD, thrust 0..1)."""
    mask = int(msg.type_mask)
    attitude = None
    if not mask & ATT_IGNORE_ATTITUDE:
        attitude = attitude_from_quaternion_ned(np.array(_finite(tuple(msg.q), "q")))
    rate_bits = (ATT_IGNORE_ROLL_RATE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_YAW_RATE)
    rates = None
    if not all(mask & b for b in rate_bits):
        frd = _finite((msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), "body rates")
        frd = tuple(0.0 if mask & b else v for b, v in zip(rate_bits, frd, strict=True))
        rates = frd_to_body(np.array(frd))
    thrust = None
    if not mask & ATT_IGNORE_THRUST:
        thrust = float(np.clip(_finite((msg.thrust,), "thrust")[0], 0.0, 1.0))
    if attitude is None and rates is None and thrust is None:
        raise SetpointError("type_mask ignores everything")
    return AttitudeTarget(attitude, rates, thrust)


def _vector(msg: Any, names: tuple[str, str, str], ignored: bool) -> FloatArray | None:
    if ignored:
        return None
    return ned_to_world(np.array(_finite(tuple(float(getattr(msg, n)) for n in names), names[0])))


def position_target(msg: Any) -> PositionTarget:
    """Decode SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED; each triple is used whole or not at all."""
    if int(msg.coordinate_frame) != MAV_FRAME_LOCAL_NED:
        raise SetpointError(f"coordinate_frame {msg.coordinate_frame} unsupported (only LOCAL_NED)")
    mask = int(msg.type_mask)
    position = _vector(msg, ("x", "y", "z"), bool(mask & POS_IGNORE_POSITION))
    velocity = _vector(msg, ("vx", "vy", "vz"), bool(mask & POS_IGNORE_VELOCITY))
    accel = None if mask & POS_FORCE else _vector(msg, ("afx", "afy", "afz"), bool(mask & POS_IGNORE_ACCEL))
    yaw = None if mask & POS_IGNORE_YAW else yaw_ned_to_world(_finite((msg.yaw,), "yaw")[0])
    yaw_rate = None if mask & POS_IGNORE_YAW_RATE else -_finite((msg.yaw_rate,), "yaw_rate")[0]
    if position is None and velocity is None and accel is None:
        raise SetpointError("type_mask ignores position, velocity and acceleration")
    return PositionTarget(position, velocity, accel, yaw, yaw_rate)
