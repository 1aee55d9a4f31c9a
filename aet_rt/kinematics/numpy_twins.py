"""numpy's results on a few floats, without numpy's call overhead, for the per-tick paths.

On a 3-vector or one float, numpy's per-call overhead (``np.cross``, ``np.clip``) costs far more than the IEEE
operations themselves, which Python floats do directly. Each helper gives bit for bit what numpy gives (tests
compare them on random and edge values: ±0, ±inf, NaN, values on the bounds).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from aet_rt.kinematics.so3 import FloatArray


def clip_float(x: float, lo: float, hi: float) -> float:
    """``float(np.clip(x, lo, hi))`` for ``lo <= hi``: NaN stays NaN, −0.0 clipped at 0.0 stays −0.0 (as numpy)."""
    v = lo if x < lo else x
    return hi if v > hi else v


def cross3(a: FloatArray | Sequence[float], b: FloatArray | Sequence[float]) -> FloatArray:
    """``np.cross(a, b)`` of two 3-vectors: the same products and differences, in the same order."""
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else a
    b0, b1, b2 = b.tolist() if isinstance(b, np.ndarray) else b
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))
