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

_F64 = np.dtype(np.float64)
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


_new = object.__new__
_set_value = Stamped.__dict__["value"].__set__
_set_stamp = Stamped.__dict__["stamp"].__set__
_set_valid = Stamped.__dict__["valid"].__set__


def stamped(value: T, stamp: float, valid: bool) -> Stamped[T]:
    """``Stamped(value, stamp, valid)`` for the store's write path: the slots set directly, without the frozen
    dataclass's ``__init__`` (three ``object.__setattr__`` by name); the same frozen object."""
    s: Stamped[T] = _new(Stamped)
    _set_value(s, value)
    _set_stamp(s, stamp)
    _set_valid(s, valid)
    return s


def frozen_array(values: Any, shape: tuple[int, ...], name: str) -> FloatArray:
    """A read-only float64 copy of ``values`` with exactly ``shape`` (the writer keeps its own buffer)."""
    if type(values) is np.ndarray and values.dtype is _F64 and values.shape == shape:
        array = values.copy("K")  # the usual case: a float64 array of the right shape, as np.array would copy it
        array.setflags(write=False)
        return array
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
