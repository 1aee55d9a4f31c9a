"""NED/FRD ↔ ENU/FLU at the emulated flight board's MAVLink edge, on top of :mod:`aet_rt.devices.frames`.

The sim's world is z up and its body FLU (:mod:`aet_rt.sim.quadrotor`); its world axes are ENU (x east, y north),
the convention of the runtime's MAVLink driver, whose conversions are reused here so both ends of the link agree
by construction. This module adds what the emulator needs on rotation matrices R_I^V (body FLU → world ENU):
NED attitude matrices, quaternions and ZYX Euler angles. Each change of axes is its own inverse.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from aet_rt.devices.frames import (
    FRD_TO_FLU,
    NED_TO_ENU,
    FloatArray,
    enu_to_ned,
    flu_to_frd,
    quaternion_enu_flu_to_ned_frd,
    quaternion_ned_frd_to_enu_flu,
    yaw_enu_to_ned,
)

world_to_ned = enu_to_ned
"""A world vector (position, velocity, acceleration) ENU → NED; also NED → ENU."""
ned_to_world = enu_to_ned
body_to_frd = flu_to_frd
"""A body vector (rate, specific force, body velocity) FLU → FRD; also FRD → FLU."""
frd_to_body = flu_to_frd
yaw_world_to_ned = yaw_enu_to_ned
"""Heading counter-clockwise from east (ENU) → clockwise from north (NED); also the inverse."""
yaw_ned_to_world = yaw_enu_to_ned

__all__ = [
    "FloatArray",
    "attitude_from_ned",
    "attitude_from_quaternion_ned",
    "attitude_to_ned",
    "body_to_frd",
    "euler_ned",
    "frd_to_body",
    "ned_to_world",
    "quaternion_ned",
    "world_to_ned",
    "yaw_ned_to_world",
    "yaw_world_to_ned",
]


def attitude_to_ned(R: FloatArray) -> FloatArray:
    """R_I^V (body FLU → world ENU) as the rotation body FRD → world NED."""
    out: FloatArray = NED_TO_ENU @ np.asarray(R, dtype=np.float64) @ FRD_TO_FLU
    return out


attitude_from_ned = attitude_to_ned


def quaternion_ned(R: FloatArray) -> FloatArray:
    """MAVLink attitude quaternion (w, x, y, z), FRD → NED, w ≥ 0, from the sim's R_I^V."""
    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()
    return quaternion_enu_flu_to_ned_frd(np.array([w, x, y, z]))


def attitude_from_quaternion_ned(q_wxyz: FloatArray) -> FloatArray:
    """The sim's R_I^V from a MAVLink quaternion (w, x, y, z) FRD → NED (normalised first).

    Raises ValueError for a quaternion without direction (zero, NaN).
    """
    w, x, y, z = quaternion_ned_frd_to_enu_flu(q_wxyz)
    out: FloatArray = Rotation.from_quat([x, y, z, w]).as_matrix()
    return out


def euler_ned(R: FloatArray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad, ZYX intrinsic, of the NED/FRD attitude — MAVLink ATTITUDE's angles."""
    yaw, pitch, roll = Rotation.from_matrix(attitude_to_ned(R)).as_euler("ZYX")
    return float(roll), float(pitch), float(yaw)
