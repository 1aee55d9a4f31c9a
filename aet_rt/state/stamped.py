"""A value with the clock time it refers to and whether it can be trusted; read-only numpy helpers."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np
import numpy.typing as npt

from aet_rt.state.errors import FieldValueError

T = TypeVar("T")
FloatArray = npt.NDArray[np.float64]

NEVER = -math.inf  # the stamp of a field that was never written: infinitely old


@dataclass(frozen=True, slots=True)
class Stamped(Generic[T]):
    """``value`` as of clock time ``stamp`` (seconds, the scheduler's clock); ``valid`` False if not trusted."""

    value: T
    stamp: float = NEVER
    valid: bool = False

    def age(self, now: float) -> float:
        """Seconds since ``stamp`` (infinite for a field never written)."""
        return now - self.stamp

    def is_fresh(self, now: float, max_age: float) -> bool:
        """Valid and no older than ``max_age`` seconds."""
        return self.valid and self.age(now) <= max_age


def frozen_array(values: Any, shape: tuple[int, ...], name: str) -> FloatArray:
    """A read-only float64 copy of ``values`` with exactly ``shape`` (the writer keeps its own buffer)."""
    try:
        array = np.array(values, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise FieldValueError(name, f"not a numeric array: {exc}") from exc
    if array.shape != shape:
        raise FieldValueError(name, f"shape {array.shape}, expected {shape}")
    array.setflags(write=False)
    return array


def nan_array(shape: tuple[int, ...]) -> FloatArray:
    array = np.full(shape, np.nan)
    array.setflags(write=False)
    return array
