"""Limit checks: bending disks |w_i| ≤ α_max,i, motor travel |D| and motor speed |Ḋ| (docs/arm-model.md#limits)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.so3 import FloatArray

BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class LimitReport:
    """Per-section / per-motor flags and usage ratios (value / limit); batch leading dims are kept."""

    bending_ratio: FloatArray  # (..., 3)
    travel_ratio: FloatArray  # (..., 6)
    speed_ratio: FloatArray | None  # (..., 6), None when no rate was given

    @property
    def bending_ok(self) -> BoolArray:
        out: BoolArray = self.bending_ratio <= 1.0 + 1e-12
        return out

    @property
    def travel_ok(self) -> BoolArray:
        out: BoolArray = self.travel_ratio <= 1.0
        return out

    @property
    def speed_ok(self) -> BoolArray | None:
        return None if self.speed_ratio is None else self.speed_ratio <= 1.0

    @property
    def ok(self) -> BoolArray:
        """True where every limit holds, shape (...) (a numpy bool scalar for one reading)."""
        good = np.all(self.bending_ok, axis=-1) & np.all(self.travel_ok, axis=-1)
        speed = self.speed_ok
        if speed is not None:
            good = good & np.all(speed, axis=-1)
        out: BoolArray = good
        return out

    def violations(self) -> list[str]:
        """Human-readable list of what is violated (single reading)."""
        out = [f"section {i + 1} bending at {100 * r:.1f}% of α_max" for i, r in enumerate(self.bending_ratio) if r > 1]
        out += [f"motor {i + 1} travel at {100 * r:.1f}% of limit" for i, r in enumerate(self.travel_ratio) if r > 1]
        if self.speed_ratio is not None:
            out += [f"motor {i + 1} speed at {100 * r:.1f}% of limit" for i, r in enumerate(self.speed_ratio) if r > 1]
        return out


def bending_ratio(w: FloatArray, alpha_max: FloatArray) -> FloatArray:
    out: FloatArray = np.hypot(w[..., 0], w[..., 1]) / alpha_max
    return out


def project_to_disks(w: FloatArray, alpha_max: FloatArray) -> FloatArray:
    """Radial projection of each w_i onto its disk |w_i| ≤ α_max,i (identity inside)."""
    a = np.hypot(w[..., 0], w[..., 1])
    scale = np.minimum(1.0, alpha_max / np.maximum(a, 1e-300))
    out: FloatArray = w * scale[..., None]
    return out
