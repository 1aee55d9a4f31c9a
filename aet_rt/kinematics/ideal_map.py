"""The ideal eq.-(3) motor map D_i = −r_i Σ_{j≤i} w_j (KINEMATICS.md §3), used when no calibration is configured.

Same interface as the calibrated :class:`aet_rt.kinematics.motor_map.MotorMap`: ``shape_from_motors`` and
``motors_from_shape``; D is (D_r1, D_p1, D_r2, D_p2, D_r3, D_p3) in mm, cumulative along the arm.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from aet_rt.kinematics.shape import ArmShape
from aet_rt.kinematics.so3 import FloatArray

MM_PER_M = 1000.0


class MotorMapLike(Protocol):
    def shape_from_motors(self, D_mm: FloatArray) -> ArmShape: ...

    def motors_from_shape(self, shape: ArmShape) -> FloatArray: ...


class IdealMotorMap:
    """w_i = −D_i/r_i + D_{i−1}/r_{i−1} (tendons at one radius per section); no coupling gains, no offsets."""

    def __init__(self, radii_m: FloatArray) -> None:
        self.radii_m = np.asarray(radii_m, dtype=np.float64).reshape(3)

    def shape_from_motors(self, D_mm: FloatArray) -> ArmShape:
        D = np.asarray(D_mm, dtype=np.float64).reshape(*np.shape(D_mm)[:-1], 3, 2) / MM_PER_M
        cum = -D / self.radii_m[:, None]  # Σ_{j≤i} w_j
        return ArmShape(np.diff(cum, axis=-2, prepend=np.zeros_like(cum[..., :1, :])))

    def motors_from_shape(self, shape: ArmShape) -> FloatArray:
        cum = np.cumsum(shape.w, axis=-2)
        D = -self.radii_m[:, None] * cum * MM_PER_M
        out: FloatArray = D.reshape(*D.shape[:-2], 6)
        return out
