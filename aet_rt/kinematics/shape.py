"""The arm's shape: per-section configuration w_i = α_i(−cos β_i, sin β_i) (docs/arm-model.md#one-section)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

N_SECTIONS = 3


@dataclass(frozen=True, slots=True)
class ArmConfiguration:
    """Configuration of the three sections; ``w`` has shape (3, 2) for one reading or (N, 3, 2) for a batch."""

    w: FloatArray

    def __post_init__(self) -> None:
        w = np.array(self.w, dtype=np.float64)
        if w.ndim < 2 or w.shape[-2:] != (N_SECTIONS, 2):
            raise ValueError(f"w must have shape (..., {N_SECTIONS}, 2), got {w.shape}")
        w.setflags(write=False)
        object.__setattr__(self, "w", w)

    @classmethod
    def from_alpha_beta(cls, alpha: FloatArray, beta: FloatArray) -> ArmConfiguration:
        """From bending angles α and direction angles β (rad), each of shape (..., 3)."""
        alpha = np.asarray(alpha, dtype=np.float64)
        beta = np.asarray(beta, dtype=np.float64)
        return cls(np.stack([-alpha * np.cos(beta), alpha * np.sin(beta)], axis=-1))

    @property
    def alpha(self) -> FloatArray:
        """Bending angle of each section (rad), shape (..., 3)."""
        out: FloatArray = np.hypot(self.w[..., 0], self.w[..., 1])
        return out

    @property
    def beta(self) -> FloatArray:
        """Direction angle of each section (rad, atan2(w_y, −w_x)), shape (..., 3)."""
        out: FloatArray = np.arctan2(self.w[..., 1], -self.w[..., 0])
        return out

    @property
    def q(self) -> FloatArray:
        """The flat 6-vector (w_1x, w_1y, w_2x, w_2y, w_3x, w_3y) used by FK/IK, shape (..., 6)."""
        return self.w.reshape(*self.w.shape[:-2], 2 * N_SECTIONS)
