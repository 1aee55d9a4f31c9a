"""The three-section arm's tip pose and its 6×6 Jacobian in plain floats, for the IK inner loop and the planner.

Constant-curvature sections (docs/arm-model.md): the same model and formulas as the array forms, which the tests
compare it with; numpy's per-call overhead would dominate this 3×3 algebra. Rotation matrices are row-major
9-tuples (:mod:`aet_rt.kinematics.mat3`); the Jacobian is a list of six 6-columns.
"""

from __future__ import annotations

import math

from aet_rt.kinematics.mat3 import IDENTITY, SERIES_BELOW, Mat3, Vec3, mat_mul, mat_vec


def section_coefficients(wx: float, wy: float) -> tuple[float, float, float, float, float, float]:
    """a², A, B, C, B₁, S₁ of one section."""
    a2 = wx * wx + wy * wy
    if a2 < SERIES_BELOW * SERIES_BELOW:  # through a⁴: see SERIES_BELOW for the remainder
        a4 = a2 * a2
        return (a2, 1 - a2 / 6 + a4 / 120, 0.5 - a2 / 24 + a4 / 720, 1 / 6 - a2 / 120 + a4 / 5040,
                -1 / 12 + a2 / 180 - a4 / 6720, -1 / 3 + a2 / 30 - a4 / 840)  # fmt: skip
    a = math.sqrt(a2)
    s, c = math.sin(a), math.cos(a)
    A = s / a
    B = (1.0 - c) / a2
    C = (a - s) / (a2 * a)
    return (a2, A, B, C, (a * s - 2.0 * (1.0 - c)) / (a2 * a2), (a * c - s) / (a2 * a))


def fk(q: list[float], L: Vec3, tool: Vec3) -> tuple[Vec3, Mat3]:
    """Tip position and rotation in B for q = (w1x, w1y, w2x, w2y, w3x, w3y)."""
    R: Mat3 = IDENTITY
    px = py = pz = 0.0
    for i in range(3):
        wx, wy = q[2 * i], q[2 * i + 1]
        a2, A, B, _, _, _ = section_coefficients(wx, wy)
        Li = L[i]
        dx, dy, dz = mat_vec(R, Li * B * wy, -Li * B * wx, Li * A)
        px, py, pz = px + dx, py + dy, pz + dz
        bxy = B * wx * wy
        R = mat_mul(R, (1.0 - B * wy * wy, bxy, A * wy, bxy, 1.0 - B * wx * wx, -A * wx,
                        -A * wy, A * wx, 1.0 - B * a2))  # fmt: skip
    tx, ty, tz = mat_vec(R, *tool)
    return (px + tx, py + ty, pz + tz), R


def fk_jacobian(q: list[float], L: Vec3, tool: Vec3) -> tuple[Vec3, Mat3, list[list[float]]]:
    """Tip position, rotation and the 6×6 Jacobian (columns [v; ω] in B) for q."""
    R: Mat3 = IDENTITY
    px = py = pz = 0.0
    frames: list[tuple[Mat3, Mat3, float, float, float]] = []  # (R_{B,S_{i−1}}, R_{B,S_i}, p_{B,S_i})
    parts: list[tuple[Vec3, Vec3, Vec3, Vec3]] = []  # (∂p/∂wx, ∂p/∂wy, J_r e_x, J_r e_y) in local frames
    for i in range(3):
        wx, wy = q[2 * i], q[2 * i + 1]
        a2, A, B, C, B1, S1 = section_coefficients(wx, wy)
        Li = L[i]
        dx, dy, dz = mat_vec(R, Li * B * wy, -Li * B * wx, Li * A)
        px, py, pz = px + dx, py + dy, pz + dz
        bxy = B * wx * wy
        R_prev = R
        R = mat_mul(R, (1.0 - B * wy * wy, bxy, A * wy, bxy, 1.0 - B * wx * wx, -A * wx,
                        -A * wy, A * wx, 1.0 - B * a2))  # fmt: skip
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
    tx, ty, tz = mat_vec(R, *tool)
    ex, ey, ez = px + tx, py + ty, pz + tz
    cols: list[list[float]] = []
    for (R_prev, R_i, sx, sy, sz), (dpx, dpy, jrx, jry) in zip(frames, parts, strict=True):
        lx, ly, lz = ex - sx, ey - sy, ez - sz
        for dp, jr in ((dpx, jrx), (dpy, jry)):
            ox, oy, oz = mat_vec(R_i, *jr)
            vx, vy, vz = mat_vec(R_prev, *dp)
            cols.append([vx + oy * lz - oz * ly, vy + oz * lx - ox * lz, vz + ox * ly - oy * lx, ox, oy, oz])
    return (ex, ey, ez), R, cols
