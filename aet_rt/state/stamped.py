"""A value with the clock time it refers to and whether it can be trusted; read-only numpy helpers."""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np
import numpy.typing as npt

from aet_rt.state.errors import FieldValueError
from protocols.records import record_maker

T = TypeVar("T")
FloatArray = npt.NDArray[np.float64]

_F64 = np.dtype(np.float64)
_SEQUENCES = (list, tuple)
_frombuffer = np.frombuffer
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


stamped = record_maker(Stamped)
"""``Stamped(value, stamp, valid)`` for the store's write path, from a value the store has already checked."""


def frozen_array(values: Any, shape: tuple[int, ...], name: str) -> FloatArray:
    """A read-only float64 copy of ``values`` with exactly ``shape`` (the writer keeps its own buffer).

    The records of the 1 kHz and 500 Hz paths hand over float64 arrays or short lists of floats: they are copied
    into an immutable ``bytes`` and viewed, read-only from birth (no ``setflags``), which costs half of
    ``np.array`` + ``setflags``; an array already viewing ``bytes`` cannot change, so it is shared, not copied.
    Anything else takes the general path, which names the field when it refuses."""
    if type(values) is np.ndarray:
        if values.dtype is _F64 and values.shape == shape:
            if _immutable(values):  # another record's array (or a frozen constant): nobody can write it, share it
                return values
            if len(shape) == 1:
                return _frombuffer(values.tobytes())
            return _frombuffer(values.tobytes()).reshape(shape)
    elif len(shape) == 1 and type(values) in _SEQUENCES and len(values) == shape[0]:
        try:
            return _frombuffer(_packer(shape[0])(*values))
        except (struct.error, TypeError, ValueError, OverflowError):
            pass  # not plain numbers: np.array decides (it converts more than struct does, e.g. None → NaN)
    try:
        array = np.array(values, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise FieldValueError(name, f"not a numeric array: {exc}") from exc
    if array.shape != shape:
        raise FieldValueError(name, f"shape {array.shape}, expected {shape}")
    array.setflags(write=False)
    return array


def frozen_floats(values: Sequence[float], shape: tuple[int, ...]) -> FloatArray:
    """An immutable float64 array of ``shape`` from a flat sequence of floats in C order (a record shares it)."""
    array = _frombuffer(_packer(len(values))(*values))
    return array if len(shape) == 1 and array.shape == shape else array.reshape(shape)


def _immutable(array: FloatArray) -> bool:
    """True if ``array`` views an immutable ``bytes`` (directly, or through the array it is a view of)."""
    base: object = array.base
    if isinstance(base, np.ndarray):
        base = base.base
    return type(base) is bytes


@functools.cache
def _packer(n: int) -> Callable[..., bytes]:
    return struct.Struct(f"={n}d").pack


def nan_array(shape: tuple[int, ...]) -> FloatArray:
    array = np.full(shape, np.nan)
    array.setflags(write=False)
    return array
