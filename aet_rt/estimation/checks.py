"""Cheap input validation for the hot paths (a shape and a finiteness test, nothing more)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aet_rt.estimation.errors import EstimatorInputError


def vector(argument: str, value: ArrayLike, size: int) -> NDArray[np.float64]:
    """``value`` as a float64 array of shape (size,), finite; else EstimatorInputError."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise EstimatorInputError(argument, value, f"must be {size} numbers") from None
    if arr.shape != (size,):
        raise EstimatorInputError(argument, value, f"must have shape ({size},), not {arr.shape}")
    if not math.isfinite(float(arr.sum())):  # one reduction: NaN/inf anywhere poisons the sum
        raise EstimatorInputError(argument, value, "must be finite")
    return arr


def scalar(argument: str, value: float) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise EstimatorInputError(argument, value, "must be a number") from None
    if not math.isfinite(out):
        raise EstimatorInputError(argument, value, "must be finite")
    return out


def positive(argument: str, value: float) -> float:
    out = scalar(argument, value)
    if out <= 0.0:
        raise EstimatorInputError(argument, value, "must be > 0")
    return out


def vec3(argument: str, value: ArrayLike) -> tuple[float, float, float]:
    """Three finite floats from a (3,) array, list or tuple (the hot-path variant of :func:`vector`)."""
    shape = getattr(value, "shape", None)
    if shape is not None and shape != (3,):
        raise EstimatorInputError(argument, value, f"must have shape (3,), not {shape}")
    if isinstance(value, str | bytes):
        raise EstimatorInputError(argument, value, "must be 3 numbers")
    try:
        a, b, c = value  # type: ignore[misc]
        out = (float(a), float(b), float(c))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise EstimatorInputError(argument, value, "must be 3 numbers") from None
    if not math.isfinite(out[0] + out[1] + out[2]):
        raise EstimatorInputError(argument, value, "must be finite")
    return out
