"""NED/FRD ↔ ENU/FLU at the emulated flight board's MAVLink edge, on top of :mod:`aet_rt.devices.frames`.

The sim's world is z up and its body FLU (:mod:`aet_rt.sim.quadrotor`); its world axes are ENU (x east, y north),
the convention of the runtime's MAVLink driver, whose conversions are reused here so both ends of the link agree
by construction. This module adds what the emulator needs on rotation matrices R_I^V (body FLU → world ENU):
NED attitude matrices, quaternions and ZYX Euler angles. Each change of axes is its own inverse.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from aet_rt.devices.frames import (
    FRD_TO_FLU,
    NED_TO_ENU,
    FloatArray,
    enu_to_ned,
    flu_to_frd,
    quaternion_ned_frd_to_enu_flu,
    yaw_enu_to_ned,
)

Mat3 = tuple[float, float, float, float, float, float, float, float, float]  # row-major 3×3
_HALF_SQRT2 = math.sqrt(0.5)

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
    "quaternion_ned_rows",
    "quaternion_xyzw",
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
    """MAVLink attitude quaternion (w, x, y, z), FRD → NED, w ≥ 0, from the sim's R_I^V (an orthonormal matrix).

    Closed form (the boards' 1 kHz neighbourhood): R's quaternion by the largest pivot, then the change of axes
    of :func:`aet_rt.devices.frames.quaternion_enu_flu_to_ned_frd`, expanded."""
    r = np.asarray(R, dtype=np.float64).ravel().tolist()
    return np.array(quaternion_ned_rows((r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8])))


def quaternion_ned_rows(R: Mat3) -> list[float]:
    """:func:`quaternion_ned` of a row-major tuple, as a list (w, x, y, z)."""
    x, y, z, w = quaternion_xyzw(R)
    h = _HALF_SQRT2
    q = [h * (w + z), h * (x + y), h * (x - y), h * (w - z)]
    return q if q[0] >= 0.0 else [-c for c in q]


def quaternion_xyzw(R: Mat3) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix: the largest-pivot method scipy's from_matrix uses.

    The pivot cases written out (the IMUs and the board call this thousands of times per simulated second)."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    trace = r0 + r4 + r8
    # the first of equal maxima of (r0, r4, r8, trace), as numpy's argmax
    i, best = 0, r0
    if r4 > best:
        i, best = 1, r4
    if r8 > best:
        i, best = 2, r8
    if trace > best:
        i = 3
    if i == 3:
        q0, q1, q2, q3 = r7 - r5, r2 - r6, r3 - r1, 1.0 + trace
    elif i == 0:
        q0, q1, q2, q3 = 1.0 - trace + 2.0 * r0, r3 + r1, r6 + r2, r7 - r5
    elif i == 1:
        q0, q1, q2, q3 = r1 + r3, 1.0 - trace + 2.0 * r4, r7 + r5, r2 - r6
    else:
        q0, q1, q2, q3 = r2 + r6, r5 + r7, 1.0 - trace + 2.0 * r8, r3 - r1
    norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return (q0 / norm, q1 / norm, q2 / norm, q3 / norm)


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
