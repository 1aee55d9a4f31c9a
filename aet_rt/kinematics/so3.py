"""Rotation helpers shared by the kinematics, calibration and estimation code (numpy, batch-friendly).

A section's configuration is its in-plane rotation vector w = (w_x, w_y) = α(−cos β, sin β)
(docs/arm-model.md#one-section); its end-disk rotation is exp([w]×) with the series branch near a = |w| → 0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.mat3 import SERIES_BELOW as SERIES_BELOW  # one small-angle rule for arrays and floats

FloatArray = NDArray[np.float64]


def abc_coefficients(a: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A = sin a / a, B = (1 − cos a)/a², C = (a − sin a)/a³, with their series below SERIES_BELOW."""
    a = np.asarray(a, dtype=np.float64)
    small = a < SERIES_BELOW
    safe = np.where(small, 1.0, a)
    a2 = a * a
    a4 = a2 * a2  # the series through a⁴, as the float forms (mat3.SERIES_BELOW: their remainder)
    A = np.where(small, 1.0 - a2 / 6.0 + a4 / 120.0, np.sin(safe) / safe)
    B = np.where(small, 0.5 - a2 / 24.0 + a4 / 720.0, (1.0 - np.cos(safe)) / (safe * safe))
    C = np.where(small, 1.0 / 6.0 - a2 / 120.0 + a4 / 5040.0, (safe - np.sin(safe)) / (safe**3))
    return A, B, C


def skew(v: FloatArray) -> FloatArray:
    """[v]× for v of shape (..., 3)."""
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], axis=-1),
            np.stack([v[..., 2], z, -v[..., 0]], axis=-1),
            np.stack([-v[..., 1], v[..., 0], z], axis=-1),
        ],
        axis=-2,
    )


def exp_so3(v: FloatArray) -> FloatArray:
    """Rotation matrices exp([v]×) for rotation vectors v of shape (..., 3)."""
    v = np.asarray(v, dtype=np.float64)
    a = np.linalg.norm(v, axis=-1)
    A, B, _ = abc_coefficients(a)
    K = skew(v)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + A[..., None, None] * K + B[..., None, None] * (K @ K)


def section_rotation(w: FloatArray) -> FloatArray:
    """End-disk rotation of one section relative to its base disk, from w of shape (..., 2)."""
    w = np.asarray(w, dtype=np.float64)
    v = np.concatenate([w, np.zeros((*w.shape[:-1], 1))], axis=-1)
    return exp_so3(v)


def rot_x(angle: float) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def zyx_pitch_roll(R: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pitch and roll (rad) of R = Rz(yaw)·Ry(pitch)·Rx(roll), pitch within ±π/2 (WitMotion's convention)."""
    R = np.asarray(R, dtype=np.float64)
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return pitch, roll


def gravity_in_disk(pitch: FloatArray, roll: FloatArray) -> FloatArray:
    """u = Rᵀe_z for ZYX pitch/roll (rad): yaw-free and branch-free (docs/arm-model.md#frames)."""
    pitch = np.asarray(pitch, dtype=np.float64)
    roll = np.asarray(roll, dtype=np.float64)
    cp = np.cos(pitch)
    return np.stack([-np.sin(pitch), np.sin(roll) * cp, np.cos(roll) * cp], axis=-1)


def angle_between(u: FloatArray, v: FloatArray) -> FloatArray:
    """Angle (rad) between unit vectors along the last axis, robust near 0 and π."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    cross = np.linalg.norm(np.cross(u, v), axis=-1)
    dot = np.sum(u * v, axis=-1)
    out: FloatArray = np.arctan2(cross, dot)
    return out
