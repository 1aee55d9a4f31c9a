"""Every record maker builds the object its class's constructor builds from the same valid values.

The classes are the ones the code itself makes makers for: every module of ``protocols`` and ``aet_rt`` that calls
``record_maker`` or ``record_slots`` is imported, and each class in the makers' registry is checked with the maker
the code uses and with its slot setters. The
values come from the field types (arrays of an ``_ARRAYS`` record are immutable float64 of the declared shape, as
the callers of those makers hand over); a field type this file cannot yet make an example of fails the test.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import random
import re
import typing
from collections.abc import Callable
from dataclasses import FrozenInstanceError, InitVar, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from aet_rt.state.stamped import frozen_floats
from protocols.records import checks_only, makers, record_maker, record_slots

ROOT = Path(__file__).resolve().parents[2]


def _maker_calls() -> dict[str, set[str]]:
    """Per module of ``protocols`` and ``aet_rt`` that makes makers, the names of the classes it makes them for."""
    calls: dict[str, set[str]] = {}
    for package in ("protocols", "aet_rt"):
        for path in sorted((ROOT / package).rglob("*.py")):
            if path == ROOT / "protocols" / "records.py":
                continue
            classes = set(_MAKER_CALL.findall(path.read_text(encoding="utf-8")))
            if classes:
                calls[".".join(path.relative_to(ROOT).with_suffix("").parts)] = classes
    for name in calls:
        importlib.import_module(name)
    return calls


_MAKER_CALL = re.compile(r"\brecord_(?:maker|slots)\((\w+)\)")
CALLS = _maker_calls()
MADE = sorted(makers().items(), key=lambda item: f"{item[0].__module__}.{item[0].__qualname__}")


def _example(owner: type, name: str, hint: Any, rng: random.Random) -> Any:
    """A valid value of type ``hint`` for field ``name`` of ``owner``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is bool:
        return rng.random() < 0.5
    if hint is int:
        return rng.randrange(256)
    if hint is float:
        return rng.uniform(-5.0, 5.0)
    if hint is bytes:
        return rng.randbytes(rng.randrange(9))
    if hint is str:
        return rng.choice(("a", "b", ""))
    if isinstance(hint, typing.TypeVar):
        return rng.uniform(-5.0, 5.0)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return rng.choice(list(hint))
    if origin is tuple and args and args[-1] is not Ellipsis:
        return tuple(_example(owner, name, arg, rng) for arg in args)
    if origin is np.ndarray:
        shape = owner._ARRAYS[name]  # type: ignore[attr-defined]
        return frozen_floats([rng.uniform(-5.0, 5.0) for _ in range(int(np.prod(shape)))], shape)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return hint(*_examples(hint, rng))
    raise AssertionError(f"no example value for {owner.__qualname__}.{name} of type {hint!r}: teach _example it")


def _examples(cls: type, rng: random.Random) -> list[Any]:
    hints = typing.get_type_hints(cls)
    return [_example(cls, f.name, hints[f.name], rng) for f in dataclasses.fields(cls)]


def _slots(cls: type) -> list[str]:
    return [s for klass in cls.__mro__ for s in vars(klass).get("__slots__", ()) if s != "__weakref__"]


def _assert_same_record(got: Any, want: Any) -> None:
    cls = type(want)
    assert type(got) is cls
    assert got == want
    assert not hasattr(got, "__dict__")
    for slot in _slots(cls):  # the very same member objects, and no slot filled on one side only
        assert hasattr(got, slot) == hasattr(want, slot), slot
        if hasattr(want, slot):
            assert getattr(got, slot) is getattr(want, slot), slot
    try:
        want_hash = hash(want)
    except TypeError:  # an array member: neither is hashable
        with pytest.raises(TypeError):
            hash(got)
    else:
        assert hash(got) == want_hash
    for f in dataclasses.fields(cls):
        with pytest.raises(FrozenInstanceError):
            setattr(got, f.name, getattr(want, f.name))


def test_every_maker_the_code_makes_is_checked_here() -> None:
    made = {(cls.__module__, cls.__name__) for cls, _ in MADE}
    for module, classes in CALLS.items():
        for name in classes:
            cls = getattr(importlib.import_module(module), name)
            assert (cls.__module__, cls.__name__) in made, (module, name)
    assert sum(map(len, CALLS.values())) >= 10, CALLS


@pytest.mark.parametrize(("cls", "make"), MADE, ids=[cls.__qualname__ for cls, _ in MADE])
def test_maker_builds_what_the_constructor_builds(cls: type, make: Callable[..., Any]) -> None:
    rng = random.Random(cls.__qualname__)
    for _ in range(25):
        values = _examples(cls, rng)
        _assert_same_record(make(*values), cls(*values))
        named = {f.name: v for f, v in zip(dataclasses.fields(cls), values, strict=True)}
        _assert_same_record(make(**named), cls(**named))
        required = [v for f, v in zip(dataclasses.fields(cls), values, strict=True)
                    if f.default is dataclasses.MISSING]
        _assert_same_record(make(*required), cls(*required))  # the defaults are the class's
        blank, setters = record_slots(cls)
        record = blank()
        for set_field, value in zip(setters, values, strict=True):
            set_field(record, value)
        _assert_same_record(record, cls(*values))
    with pytest.raises(TypeError):
        make(*values, None)


@dataclass(frozen=True, slots=True)
class _Plain:
    a: int
    b: str = "b"


def test_a_maker_keeps_the_constructors_signature_and_defaults() -> None:
    make = record_maker(_Plain)
    _assert_same_record(make(1), _Plain(1))
    _assert_same_record(make(b="x", a=2), _Plain(2, "x"))
    with pytest.raises(TypeError):
        make()


class _Checked:
    __slots__ = ()

    @checks_only
    def __post_init__(self) -> None:
        pass


@dataclass(frozen=True, slots=True)
class _WithCheck(_Checked):
    a: int


def test_a_post_init_marked_checks_only_is_accepted() -> None:
    _assert_same_record(record_maker(_WithCheck)(3), _WithCheck(3))


@dataclass(frozen=True, slots=True)
class _Derived:
    a: int
    double: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "double", 2 * self.a)


@dataclass(frozen=True, slots=True)
class _NoInit:
    a: int
    b: int = field(init=False, default=0)


@dataclass(frozen=True, slots=True)
class _InitVar:
    a: int
    scale: InitVar[int] = 1


@dataclass(frozen=True, slots=True)
class _Factory:
    a: list[int] = field(default_factory=list)


@dataclass(frozen=True, slots=True, kw_only=True)
class _KwOnly:
    a: int


@dataclass(frozen=True)
class _NotSlotted:
    a: int


@dataclass(slots=True)
class _NotFrozen:
    a: int


class _NotADataclass:
    __slots__ = ("a",)


@dataclass(frozen=True, slots=True)
class _OwnNew:
    a: int

    def __new__(cls, *args: Any) -> _OwnNew:
        return super().__new__(cls)


@dataclass(frozen=True, slots=True)
class _ClashingName:
    _rm_record: int


@dataclass(frozen=True, slots=True)
class _WithClassVar:
    LIMIT: ClassVar[int] = 3
    a: int


REFUSED = {
    _Derived: "__post_init__", _NoInit: "init=False", _InitVar: "constructor takes", _Factory: "default_factory",
    _KwOnly: "keyword-only", _NotSlotted: "not a slot", _NotFrozen: "not frozen", _NotADataclass: "not a dataclass",
    _OwnNew: "__new__", _ClashingName: "maker's own names",
}


@pytest.mark.parametrize("cls", list(REFUSED), ids=lambda cls: cls.__name__)
def test_classes_a_maker_cannot_build_as_the_constructor_does_are_refused(cls: type) -> None:
    with pytest.raises(TypeError, match=REFUSED[cls]):
        record_maker(cls)
    assert cls not in makers()


def test_class_variables_are_not_fields() -> None:
    _assert_same_record(record_maker(_WithClassVar)(4), _WithClassVar(4))
