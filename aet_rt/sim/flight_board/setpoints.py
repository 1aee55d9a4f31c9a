"""Offboard set-points as the board holds them (world ENU / body FLU), decoded from MAVLink's NED/FRD messages."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aet_rt.kinematics.numpy_twins import clip_float
from aet_rt.sim.ned import FloatArray, attitude_from_quaternion_ned, frd_to_body, ned_to_world, yaw_ned_to_world

MAV_FRAME_LOCAL_NED = 1

# SET_ATTITUDE_TARGET type_mask (ATTITUDE_TARGET_TYPEMASK)
ATT_IGNORE_ROLL_RATE = 1
ATT_IGNORE_PITCH_RATE = 2
ATT_IGNORE_YAW_RATE = 4
ATT_IGNORE_THRUST = 64
ATT_IGNORE_ATTITUDE = 128

# SET_POSITION_TARGET_LOCAL_NED type_mask (POSITION_TARGET_TYPEMASK)
POS_IGNORE_POSITION_AXES = (1, 2, 4)  # x, y, z (NED)
POS_IGNORE_VELOCITY_AXES = (8, 16, 32)
POS_IGNORE_ACCEL_AXES = (64, 128, 256)
POS_FORCE = 512
POS_IGNORE_YAW = 1024
POS_IGNORE_YAW_RATE = 2048


class IgnoredSetpointError(ValueError):
    """A set-point message the board ignores (unsupported frame, no direction, not finite)."""


@dataclass(frozen=True, slots=True)
class OffboardAttitudeTarget:
    """Attitude R_I^V and/or body rates (FLU, rad/s; None per ignored axis → 0) and collective thrust 0..1."""

    attitude: FloatArray | None
    body_rates: FloatArray | None
    thrust: float | None


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """World position/velocity/acceleration (ENU) and heading (rad, CCW from east); None where ignored whole,
    NaN on an axis whose ignore bit alone is set."""

    position: FloatArray | None
    velocity: FloatArray | None
    acceleration: FloatArray | None
    yaw: float | None
    yaw_rate: float | None


Setpoint = OffboardAttitudeTarget | PositionTarget


def _finite(values: tuple[float, ...], what: str) -> tuple[float, ...]:
    if not all(math.isfinite(v) for v in values):
        raise IgnoredSetpointError(f"{what} not finite: {values}")
    return values


def attitude_target(msg: Any) -> OffboardAttitudeTarget:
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
        thrust = clip_float(float(_finite((msg.thrust,), "thrust")[0]), 0.0, 1.0)
    if attitude is None and rates is None and thrust is None:
        raise IgnoredSetpointError("type_mask ignores everything")
    return OffboardAttitudeTarget(attitude, rates, thrust)


def _vector(msg: Any, names: tuple[str, str, str], mask: int, bits: tuple[int, int, int]) -> FloatArray | None:
    """A NED triple in world ENU; an axis whose ignore bit is set is NaN (PX4: not controlled on that axis)."""
    used = [not mask & b for b in bits]
    if not any(used):
        return None
    ned = np.array([float(getattr(msg, n)) if u else math.nan for n, u in zip(names, used, strict=True)])
    _finite(tuple(float(v) for v, u in zip(ned, used, strict=True) if u), names[0])
    return ned_to_world(ned)


def position_target(msg: Any) -> PositionTarget:
    """Decode SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED, axis by axis as PX4 does (ignored axes NaN)."""
    if int(msg.coordinate_frame) != MAV_FRAME_LOCAL_NED:
        raise IgnoredSetpointError(f"coordinate_frame {msg.coordinate_frame} unsupported (only LOCAL_NED)")
    mask = int(msg.type_mask)
    position = _vector(msg, ("x", "y", "z"), mask, POS_IGNORE_POSITION_AXES)
    velocity = _vector(msg, ("vx", "vy", "vz"), mask, POS_IGNORE_VELOCITY_AXES)
    accel = None if mask & POS_FORCE else _vector(msg, ("afx", "afy", "afz"), mask, POS_IGNORE_ACCEL_AXES)
    yaw = None if mask & POS_IGNORE_YAW else yaw_ned_to_world(_finite((msg.yaw,), "yaw")[0])
    yaw_rate = None if mask & POS_IGNORE_YAW_RATE else -_finite((msg.yaw_rate,), "yaw_rate")[0]
    if position is None and velocity is None and accel is None:
        raise IgnoredSetpointError("type_mask ignores position, velocity and acceleration")
    return PositionTarget(position, velocity, accel, yaw, yaw_rate)
