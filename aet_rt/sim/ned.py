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
from aet_rt.kinematics.mat3 import Mat3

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
    w, x, y, z = quaternion_ned_frd_to_enu_flu(q_wxyz).tolist()
    return np.array(matrix_of_xyzw(x, y, z, w))


def euler_ned(R: FloatArray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad, ZYX intrinsic, of the NED/FRD attitude — MAVLink ATTITUDE's angles.

    ``Rotation.from_matrix(M).as_euler("ZYX")``, written out where scipy takes its plain path (M orthonormal well
    within its 1e-12 check, no gimbal lock); anything else goes to scipy itself."""
    M = attitude_to_ned(R)  # numpy's product: its signed zeros are what scipy sees
    r = M.ravel().tolist()
    angles = _euler_zyx(r) if _clearly_orthonormal(r) else None
    if angles is None:
        yaw, pitch, roll = Rotation.from_matrix(M).as_euler("ZYX").tolist()
        return roll, pitch, yaw
    return angles


# -- scipy's Rotation (1.17, Cython backend) on one rotation, for the board's per-message paths ------------------
# Each helper repeats scipy's floating-point operations in its order (tests compare them bit for bit); scipy's
# per-call overhead (from_matrix with its checks) dwarfs the arithmetic.


def matrix_of_xyzw(x: float, y: float, z: float, w: float) -> list[list[float]]:
    """``Rotation.from_quat([x, y, z, w]).as_matrix()`` as nested lists (normalised as scipy does)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0.0 or norm != norm:
        raise ValueError("Found zero norm quaternions in `quat`.")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return [
        [x2 - y2 - z2 + w2, 2.0 * (xy - zw), 2.0 * (xz + yw)],
        [2.0 * (xy + zw), -x2 + y2 - z2 + w2, 2.0 * (yz - xw)],
        [2.0 * (xz - yw), 2.0 * (yz + xw), -x2 - y2 + z2 + w2],
    ]


# from_matrix orthogonalises by SVD unless M·Mᵀ is np.isclose to I (atol 1e-12, rtol 1e-5): half these bounds
# leave room for its product's rounding (a few ulp), so a matrix passing them passes scipy's test too.
_OFF_DIAGONAL_TOL = 0.5e-12
_DIAGONAL_TOL = 0.5 * (1e-12 + 1e-5)


def _clearly_orthonormal(r: list[float]) -> bool:
    """Whether scipy's from_matrix takes neither its SVD nor its determinant error on the row-major ``r``."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
    off = (r0 * r3 + r1 * r4 + r2 * r5, r0 * r6 + r1 * r7 + r2 * r8, r3 * r6 + r4 * r7 + r5 * r8)
    diagonal = (r0 * r0 + r1 * r1 + r2 * r2, r3 * r3 + r4 * r4 + r5 * r5, r6 * r6 + r7 * r7 + r8 * r8)
    det = r0 * (r4 * r8 - r5 * r7) - r1 * (r3 * r8 - r5 * r6) + r2 * (r3 * r7 - r4 * r6)
    return (
        det > 0.5
        and all(abs(g) <= _OFF_DIAGONAL_TOL for g in off)
        and all(abs(g - 1.0) <= _DIAGONAL_TOL for g in diagonal)
    )


def _euler_zyx(r: list[float]) -> tuple[float, float, float] | None:
    """(roll, pitch, yaw) of an orthonormal row-major matrix as scipy's from_matrix + as_euler("ZYX") give them
    (Bernardes & Viollet's method on the largest-pivot quaternion); None near gimbal lock (scipy warns there)."""
    x, y, z, w = quaternion_xyzw((r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]))
    # intrinsic ZYX is extrinsic xyz: axes i, j, k = x, y, z, an even permutation
    a, b, c, d = w - y, x + z, y + w, z - x
    pitch = 2.0 * math.atan2(_hypot(c, d), _hypot(a, b))
    if abs(pitch) <= 1e-7 or abs(pitch - math.pi) <= 1e-7:
        return None
    half_sum, half_diff = math.atan2(b, a), math.atan2(d, c)
    return _wrap_pi(half_sum - half_diff), _wrap_pi(pitch - math.pi / 2), _wrap_pi(half_sum + half_diff)


def _wrap_pi(angle: float) -> float:
    if angle < -math.pi:
        return angle + 2.0 * math.pi
    return angle - 2.0 * math.pi if angle > math.pi else angle


def _hypot(a: float, b: float) -> float:
    """C's hypot, as scipy calls it (numpy's is libm's; math.hypot has its own algorithm)."""
    return float(np.hypot(a, b))
