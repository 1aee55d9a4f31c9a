"""3-vectors and 3×3 matrices as tuples of Python floats: products, transpose, hat, and the rotation exp/log maps.

For the per-tick paths of the kinematics, the controllers and the simulated vehicle, where numpy's per-call
overhead on one 3×3 product costs more than its arithmetic. Matrices are row-major 9-tuples. The batch forms on
arrays are in :mod:`aet_rt.kinematics.so3`; both take the same small-angle rule, :data:`SERIES_BELOW`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]

IDENTITY: Mat3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

# Below this angle a (rad) the coefficients A = sin a / a, B = (1 − cos a)/a², C = (a − sin a)/a³ (and the
# section's B₁, S₁ in aet_rt.kinematics.tip_kinematics) take their Taylor series through a⁴ instead of the closed
# form, whose differences of nearly equal numbers lose digits as a → 0 (1 − cos a of a = 1e-3 keeps ~10 of 16).
# The series alternate with decreasing terms, so the error is below the first term left out, a⁶/5040 for A,
# a⁶/40320 for B, a⁶/362880 for C, a⁶/453600 for B₁, a⁶/45360 for S₁: at most 2e-22 at a = 1e-3, far below the
# 1.1e-16 of rounding A (≈ 1) or B (≈ 1/2) to a double. Through a² only, the first term left out, a⁴/120 in A, is
# 8e-15 at the cut-off: 75 roundings.
SERIES_BELOW = 1e-3


def as_mat3(values: Sequence[float]) -> Mat3:
    """Nine floats (a row-major list, e.g. ``M.ravel().tolist()``) as a Mat3."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = values
    return (m0, m1, m2, m3, m4, m5, m6, m7, m8)


def mat_mul(P: Mat3, Q: Mat3) -> Mat3:
    """P·Q."""
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = P
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = Q
    return (
        p0 * q0 + p1 * q3 + p2 * q6, p0 * q1 + p1 * q4 + p2 * q7, p0 * q2 + p1 * q5 + p2 * q8,
        p3 * q0 + p4 * q3 + p5 * q6, p3 * q1 + p4 * q4 + p5 * q7, p3 * q2 + p4 * q5 + p5 * q8,
        p6 * q0 + p7 * q3 + p8 * q6, p6 * q1 + p7 * q4 + p8 * q7, p6 * q2 + p7 * q5 + p8 * q8,
    )  # fmt: skip


def mat_vec(P: Mat3, x: float, y: float, z: float) -> Vec3:
    """P·(x, y, z)."""
    return (P[0] * x + P[1] * y + P[2] * z, P[3] * x + P[4] * y + P[5] * z, P[6] * x + P[7] * y + P[8] * z)


def transpose(P: Mat3) -> Mat3:
    """Pᵀ (the inverse of a rotation)."""
    return (P[0], P[3], P[6], P[1], P[4], P[7], P[2], P[5], P[8])


def hat(x: float, y: float, z: float) -> Mat3:
    """[v]×, the matrix of v × ·."""
    return (0.0, -z, y, z, 0.0, -x, -y, x, 0.0)


def rotation_z(angle: float) -> Mat3:
    """The rotation by ``angle`` (rad) about z."""
    c, s = math.cos(angle), math.sin(angle)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def exp_rotation(x: float, y: float, z: float) -> Mat3:
    """exp([v]×) = I + A[v]× + B[v]×² (Rodrigues), with the series of A and B below :data:`SERIES_BELOW`."""
    a2 = x * x + y * y + z * z
    if a2 < SERIES_BELOW * SERIES_BELOW:
        a4 = a2 * a2
        A, B = 1.0 - a2 / 6.0 + a4 / 120.0, 0.5 - a2 / 24.0 + a4 / 720.0
    else:
        a = math.sqrt(a2)
        A, B = math.sin(a) / a, (1.0 - math.cos(a)) / a2
    bxy, bxz, byz = B * x * y, B * x * z, B * y * z
    return (
        1.0 - B * (y * y + z * z), bxy - A * z, bxz + A * y,
        bxy + A * z, 1.0 - B * (x * x + z * z), byz - A * x,
        bxz - A * y, byz + A * x, 1.0 - B * (x * x + y * y),
    )  # fmt: skip


def log_rotation(M: Mat3) -> Vec3:
    """Rotation vector of the rotation matrix M (principal branch, robust near 0 and π)."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = M
    vx, vy, vz = m7 - m5, m2 - m6, m3 - m1  # 2 sin θ · axis
    s2 = math.sqrt(vx * vx + vy * vy + vz * vz)
    c2 = m0 + m4 + m8 - 1.0  # 2 cos θ
    theta = math.atan2(s2, c2)
    if theta < 1e-6:
        return (0.5 * vx, 0.5 * vy, 0.5 * vz)
    if theta < math.pi - 1e-4:
        k = theta / s2
        return (k * vx, k * vy, k * vz)
    # Near π the antisymmetric part vanishes: take the axis from the symmetric part (largest diagonal).
    d = (m0, m4, m8)
    j = max(range(3), key=d.__getitem__)
    cos_t = c2 / 2.0
    if j == 0:
        ax = math.sqrt(max((m0 - cos_t) / (1.0 - cos_t), 0.0))
        ay, az = (m1 + m3) / (2.0 * ax * (1.0 - cos_t)), (m2 + m6) / (2.0 * ax * (1.0 - cos_t))
    elif j == 1:
        ay = math.sqrt(max((m4 - cos_t) / (1.0 - cos_t), 0.0))
        ax, az = (m1 + m3) / (2.0 * ay * (1.0 - cos_t)), (m5 + m7) / (2.0 * ay * (1.0 - cos_t))
    else:
        az = math.sqrt(max((m8 - cos_t) / (1.0 - cos_t), 0.0))
        ax, ay = (m2 + m6) / (2.0 * az * (1.0 - cos_t)), (m5 + m7) / (2.0 * az * (1.0 - cos_t))
    # Keep the sign consistent with the (small) antisymmetric part.
    if ax * vx + ay * vy + az * vz < 0.0:
        ax, ay, az = -ax, -ay, -az
    n = math.sqrt(ax * ax + ay * ay + az * az)
    return (theta * ax / n, theta * ay / n, theta * az / n)
