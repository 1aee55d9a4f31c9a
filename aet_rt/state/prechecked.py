"""Record makers for the per-tick paths whose members the code itself has already made valid.

A record class checks and freezes its array members on every construction (``ArrayRecord.__post_init__``):
right for anything built from outside values, and wasted on the 1 kHz / 500 Hz paths that hand over arrays
that are already immutable float64 of the declared shapes (from :func:`~aet_rt.state.frozen_floats`, another
record's arrays, or frozen constants). :func:`prechecked` gives such a path a maker that sets the frozen slots
directly (~0.3 µs instead of ~0.8 µs a record); the record is the same frozen object the class would build.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

from aet_rt.state.records import ArrayRecord

R = TypeVar("R", bound=ArrayRecord)
_new = object.__new__


def prechecked(cls: type[R]) -> Callable[..., R]:
    """``make(*members)`` → a ``cls`` record, every member given in field order, none checked or copied.

    Only for record classes whose construction does nothing but freeze and shape-check arrays (a class with a
    check of its own, e.g. the unit quaternion of ``UavAttitude``, is refused), and only with array members that
    are read-only float64 of the declared shapes already."""
    if cls.__post_init__ is not ArrayRecord.__post_init__:
        raise TypeError(f"{cls.__name__} checks more than its arrays' shapes: build it through the class")
    setters = tuple(cls.__dict__[f.name].__set__ for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    def make(*members: Any) -> R:
        record: R = _new(cls)
        for set_member, value in zip(setters, members, strict=True):
            set_member(record, value)
        return record

    return make
