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
    """Unit quaternion (x, y, z, w) of a rotation matrix: the largest-pivot method scipy's from_matrix uses."""
    m = (R[0:3], R[3:6], R[6:9])
    trace = R[0] + R[4] + R[8]
    decision = (R[0], R[4], R[8], trace)
    i = max(range(4), key=decision.__getitem__)  # the first of equal maxima, as numpy's argmax
    if i == 3:
        q = [m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1], 1.0 + trace]
    else:
        j, k = (i + 1) % 3, (i + 2) % 3
        q = [0.0, 0.0, 0.0, m[k][j] - m[j][k]]
        q[i] = 1.0 - trace + 2.0 * m[i][i]
        q[j] = m[j][i] + m[i][j]
        q[k] = m[k][i] + m[i][k]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)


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
