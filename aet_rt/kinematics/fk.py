"""Vectorised forward kinematics of the three-section PCC arm in the base frame B (docs/arm-model.md).

Everything takes the configuration ``w`` of shape (..., 3, 2) and section lengths ``L`` of shape (3,), and works on
any batch shape. The scalar, allocation-free twin used inside the IK loop is :mod:`aet_rt.kinematics.tip_kinematics`.
"""

from __future__ import annotations

import numpy as np

from aet_rt.kinematics.so3 import SERIES_BELOW, FloatArray, abc_coefficients


def _derivative_coefficients(a: FloatArray) -> tuple[FloatArray, FloatArray]:
    """B₁ = (a sin a − 2(1 − cos a))/a⁴ and S₁ = (a cos a − sin a)/a³ with their series near 0."""
    small = a < SERIES_BELOW
    s = np.where(small, 1.0, a)
    a2 = a * a
    b1 = np.where(small, -1.0 / 12.0 + a2 / 180.0, (s * np.sin(s) - 2.0 * (1.0 - np.cos(s))) / s**4)
    s1 = np.where(small, -1.0 / 3.0 + a2 / 30.0, (s * np.cos(s) - np.sin(s)) / s**3)
    return b1, s1


def section_rotations_translations(w: FloatArray, L: FloatArray) -> tuple[FloatArray, FloatArray]:
    """R (..., 3, 3, 3) and p (..., 3, 3) of each section relative to its base disk (SE(3) exp of (L e_z, w))."""
    wx, wy = w[..., 0], w[..., 1]
    a2 = wx * wx + wy * wy
    A, B, _ = abc_coefficients(np.sqrt(a2))
    R = np.empty((*w.shape[:-1], 3, 3))
    R[..., 0, 0] = 1.0 - B * wy * wy
    R[..., 0, 1] = B * wx * wy
    R[..., 0, 2] = A * wy
    R[..., 1, 0] = B * wx * wy
    R[..., 1, 1] = 1.0 - B * wx * wx
    R[..., 1, 2] = -A * wx
    R[..., 2, 0] = -A * wy
    R[..., 2, 1] = A * wx
    R[..., 2, 2] = 1.0 - B * a2
    p = np.stack([L * B * wy, -L * B * wx, L * A], axis=-1)
    return R, p


def section_transforms(w: FloatArray, L: FloatArray) -> FloatArray:
    """T_{S_{i−1}}^{S_i} for each section, shape (..., 3, 4, 4)."""
    R, p = section_rotations_translations(w, L)
    T = np.zeros((*w.shape[:-1], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def disk_poses(w: FloatArray, L: FloatArray) -> FloatArray:
    """T_B^{S_i} of the three end disks, shape (..., 3, 4, 4)."""
    T = section_transforms(w, L)
    out = np.empty_like(T)
    out[..., 0, :, :] = T[..., 0, :, :]
    out[..., 1, :, :] = out[..., 0, :, :] @ T[..., 1, :, :]
    out[..., 2, :, :] = out[..., 1, :, :] @ T[..., 2, :, :]
    return out


def tip_pose(w: FloatArray, L: FloatArray, tool: FloatArray) -> FloatArray:
    """T_B^E (..., 4, 4): the last disk pose with the tool offset (expressed in S_3) applied."""
    T = disk_poses(w, L)[..., 2, :, :].copy()
    T[..., :3, 3] += T[..., :3, :3] @ tool
    return T


def jacobian(w: FloatArray, L: FloatArray, tool: FloatArray) -> FloatArray:
    """Tip Jacobian (..., 6, 6): rows (linear velocity, spatial angular velocity) in B, columns q = w.flatten()."""
    wx, wy = w[..., 0], w[..., 1]
    a = np.hypot(wx, wy)
    _, B, C = abc_coefficients(a)
    B1, S1 = _derivative_coefficients(a)
    poses = disk_poses(w, L)
    tip = poses[..., 2, :3, 3] + poses[..., 2, :3, :3] @ tool
    one = np.ones_like(a)
    # ∂p_i/∂w_x, ∂p_i/∂w_y in S_{i−1}, and the right-Jacobian columns J_r e_x, J_r e_y in S_i: (..., 3, 3).
    dp = (
        L[..., None] * np.stack([B1 * wx * wy, -(B + B1 * wx * wx), S1 * wx], axis=-1),
        L[..., None] * np.stack([B + B1 * wy * wy, -B1 * wx * wy, S1 * wy], axis=-1),
    )
    jr = (
        np.stack([one - C * wy * wy, C * wx * wy, B * wy], axis=-1),
        np.stack([C * wx * wy, one - C * wx * wx, -B * wx], axis=-1),
    )
    J = np.empty((*w.shape[:-2], 6, 6))
    eye = np.broadcast_to(np.eye(3), (*w.shape[:-2], 3, 3))
    for i in range(3):
        R_prev = eye if i == 0 else poses[..., i - 1, :3, :3]
        R_i = poses[..., i, :3, :3]
        lever = tip - poses[..., i, :3, 3]
        for k in range(2):
            omega = np.einsum("...jk,...k->...j", R_i, jr[k][..., i, :])
            lin = np.einsum("...jk,...k->...j", R_prev, dp[k][..., i, :]) + np.cross(omega, lever)
            J[..., :3, 2 * i + k] = lin
            J[..., 3:, 2 * i + k] = omega
    return J


def arc_centroids(w: FloatArray, L: FloatArray) -> FloatArray:
    """Centroid of each section's arc in its base disk frame S_{i−1}, shape (..., 3, 3).

    The arc centroid, not the paper's chord midpoint: docs/arm-model.md#centre-of-mass.
    """
    wx, wy = w[..., 0], w[..., 1]
    a = np.hypot(wx, wy)
    _, B, _ = abc_coefficients(a)
    small = a < SERIES_BELOW
    s = np.where(small, 1.0, a)
    # (1 − A)/a² = (a − sin a)/a³ = C: the same coefficient, with its series.
    k = np.where(small, 1.0 / 6.0 - a * a / 120.0, (s - np.sin(s)) / s**3)
    return np.stack([L * k * wy, -L * k * wx, L * B], axis=-1)


def chord_midpoints(w: FloatArray, L: FloatArray) -> FloatArray:
    """The paper's section COM (midpoint of the two disk centres), in S_{i−1}; for comparison only."""
    _, p = section_rotations_translations(w, L)
    out: FloatArray = 0.5 * p
    return out
