"""Scalar, fused FK + Jacobian of exactly three sections, for the IK inner loop.

numpy's per-call overhead dominates 3×3 algebra (one vectorised FK + Jacobian ≈ 0.2 ms); plain float arithmetic on
locals is ~10× faster. Same model and formulas as :mod:`aet_rt.kinematics.fk` (docs/arm-model.md), which the
tests use as the reference. Rotation matrices are row-major 9-tuples; the Jacobian is a list of six 6-columns.
"""

from __future__ import annotations

import math

SERIES_BELOW = 1e-3

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]


def _coeffs(wx: float, wy: float) -> tuple[float, float, float, float, float, float]:
    """a², A, B, C, B₁, S₁ of one section."""
    a2 = wx * wx + wy * wy
    if a2 < SERIES_BELOW * SERIES_BELOW:
        return (a2, 1 - a2 / 6, 0.5 - a2 / 24, 1 / 6 - a2 / 120, -1 / 12 + a2 / 180, -1 / 3 + a2 / 30)
    a = math.sqrt(a2)
    s, c = math.sin(a), math.cos(a)
    A = s / a
    B = (1.0 - c) / a2
    C = (a - s) / (a2 * a)
    return (a2, A, B, C, (a * s - 2.0 * (1.0 - c)) / (a2 * a2), (a * c - s) / (a2 * a))


def _mul(P: Mat3, Q: Mat3) -> Mat3:
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = P
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = Q
    return (
        p0 * q0 + p1 * q3 + p2 * q6, p0 * q1 + p1 * q4 + p2 * q7, p0 * q2 + p1 * q5 + p2 * q8,
        p3 * q0 + p4 * q3 + p5 * q6, p3 * q1 + p4 * q4 + p5 * q7, p3 * q2 + p4 * q5 + p5 * q8,
        p6 * q0 + p7 * q3 + p8 * q6, p6 * q1 + p7 * q4 + p8 * q7, p6 * q2 + p7 * q5 + p8 * q8,
    )  # fmt: skip


def _mv(P: Mat3, x: float, y: float, z: float) -> Vec3:
    return (P[0] * x + P[1] * y + P[2] * z, P[3] * x + P[4] * y + P[5] * z, P[6] * x + P[7] * y + P[8] * z)


IDENTITY: Mat3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def fk(q: list[float], L: Vec3, tool: Vec3) -> tuple[Vec3, Mat3]:
    """Tip position and rotation in B for q = (w1x, w1y, w2x, w2y, w3x, w3y)."""
    R: Mat3 = IDENTITY
    px = py = pz = 0.0
    for i in range(3):
        wx, wy = q[2 * i], q[2 * i + 1]
        a2, A, B, _, _, _ = _coeffs(wx, wy)
        Li = L[i]
        dx, dy, dz = _mv(R, Li * B * wy, -Li * B * wx, Li * A)
        px, py, pz = px + dx, py + dy, pz + dz
        bxy = B * wx * wy
        R = _mul(R, (1.0 - B * wy * wy, bxy, A * wy, bxy, 1.0 - B * wx * wx, -A * wx, -A * wy, A * wx, 1.0 - B * a2))
    tx, ty, tz = _mv(R, *tool)
    return (px + tx, py + ty, pz + tz), R


def fk_jacobian(q: list[float], L: Vec3, tool: Vec3) -> tuple[Vec3, Mat3, list[list[float]]]:
    """Tip position, rotation and the 6×6 Jacobian (columns [v; ω] in B) for q."""
    R: Mat3 = IDENTITY
    px = py = pz = 0.0
    frames: list[tuple[Mat3, Mat3, float, float, float]] = []  # (R_{B,S_{i−1}}, R_{B,S_i}, p_{B,S_i})
    parts: list[tuple[Vec3, Vec3, Vec3, Vec3]] = []  # (∂p/∂wx, ∂p/∂wy, J_r e_x, J_r e_y) in local frames
    for i in range(3):
        wx, wy = q[2 * i], q[2 * i + 1]
        a2, A, B, C, B1, S1 = _coeffs(wx, wy)
        Li = L[i]
        dx, dy, dz = _mv(R, Li * B * wy, -Li * B * wx, Li * A)
        px, py, pz = px + dx, py + dy, pz + dz
        bxy = B * wx * wy
        R_prev = R
        R = _mul(R, (1.0 - B * wy * wy, bxy, A * wy, bxy, 1.0 - B * wx * wx, -A * wx, -A * wy, A * wx, 1.0 - B * a2))
        frames.append((R_prev, R, px, py, pz))
        b1xy = B1 * wx * wy
        cxy = C * wx * wy
        parts.append(
            (
                (Li * b1xy, -Li * (B + B1 * wx * wx), Li * S1 * wx),
                (Li * (B + B1 * wy * wy), -Li * b1xy, Li * S1 * wy),
                (1.0 - C * wy * wy, cxy, B * wy),
                (cxy, 1.0 - C * wx * wx, -B * wx),
            )
        )
    tx, ty, tz = _mv(R, *tool)
    ex, ey, ez = px + tx, py + ty, pz + tz
    cols: list[list[float]] = []
    for (R_prev, R_i, sx, sy, sz), (dpx, dpy, jrx, jry) in zip(frames, parts, strict=True):
        lx, ly, lz = ex - sx, ey - sy, ez - sz
        for dp, jr in ((dpx, jrx), (dpy, jry)):
            ox, oy, oz = _mv(R_i, *jr)
            vx, vy, vz = _mv(R_prev, *dp)
            cols.append([vx + oy * lz - oz * ly, vy + oz * lx - ox * lz, vz + ox * ly - oy * lx, ox, oy, oz])
    return (ex, ey, ez), R, cols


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
