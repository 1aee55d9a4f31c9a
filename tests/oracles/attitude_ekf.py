"""The attitude EKF's hot-path algebra written plainly: the covariance step with F and Q built whole, and the
rotation matrix on numpy scalars."""

from __future__ import annotations

import math

import numpy as np

from aet_rt.kinematics.so3 import FloatArray


def predict_covariance(x: FloatArray, P: FloatArray, gyro: FloatArray, dt: float, qg: float, qb: float) -> FloatArray:
    """F P Fᵀ + Q with F = [[Φ, −½dt Ξ(q)], [0, I]] and Q = [[qg·dt·Ξ Ξᵀ, 0], [0, qb·dt·I]] as flat 7×7 arrays
    (``qg`` = ¼ gyro_noise², ``qb`` = bias_walk²; Ξ Ξᵀ = I − q qᵀ for a unit quaternion)."""
    w, qx, qy, qz, bx, by, bz = x.tolist()
    gx, gy, gz = gyro.tolist()
    ax, ay, az = (gx - bx) * dt, (gy - by) * dt, (gz - bz) * dt
    angle = math.sqrt(ax * ax + ay * ay + az * az)
    c = math.cos(0.5 * angle)
    s = 0.5 if angle < 1e-9 else math.sin(0.5 * angle) / angle
    sx, sy, sz = s * ax, s * ay, s * az
    h = -0.5 * dt
    F = np.fromiter((
        c, -sx, -sy, -sz, -h * qx, -h * qy, -h * qz, sx, c, sz, -sy, h * w, -h * qz, h * qy,
        sy, -sz, c, sx, h * qz, h * w, -h * qx, sz, sy, -sx, c, -h * qy, h * qx, h * w,
        0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    ), np.float64, 49).reshape(7, 7)  # fmt: skip
    k, b = qg * dt, qb * dt
    Q = np.fromiter((
        k * (1 - w * w), -k * w * qx, -k * w * qy, -k * w * qz, 0.0, 0.0, 0.0,
        -k * qx * w, k * (1 - qx * qx), -k * qx * qy, -k * qx * qz, 0.0, 0.0, 0.0,
        -k * qy * w, -k * qy * qx, k * (1 - qy * qy), -k * qy * qz, 0.0, 0.0, 0.0,
        -k * qz * w, -k * qz * qx, -k * qz * qy, k * (1 - qz * qz), 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, b,
    ), np.float64, 49).reshape(7, 7)  # fmt: skip
    out: FloatArray = np.dot(np.dot(F, P), F.T) + Q
    return out


def rotation_matrix(q: FloatArray) -> FloatArray:
    """R (body → world) of a unit quaternion (w, x, y, z), computed on numpy scalars."""
    w, x, y, z = q
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ])  # fmt: skip
