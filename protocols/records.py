"""Record makers: a frozen, slotted dataclass record built from field values that are already valid.

A frozen dataclass's ``__init__`` sets every field through ``object.__setattr__`` by name, and its
``__post_init__`` may check them again; on a parser's or a driver's per-frame path the values come from code that
has already made them valid. :func:`record_maker` gives such a path a function with the constructor's signature
that creates the instance with ``object.__new__`` and fills each slot through its descriptor: the same frozen
object the class builds from the same values.

The function is generated once per class (as ``dataclasses`` generates ``__init__``), so a call costs what a
hand-written function of slot stores would. :func:`record_slots` hands out the checked setters themselves, for the
rare function that computes a record's values and must build it without a further call.

A class the maker could not build exactly as its constructor does is refused with a ``TypeError`` when the maker
is made: not a frozen, slotted dataclass; a custom ``__new__``; an ``InitVar``, an ``init=False``, a keyword-only
or a ``default_factory`` field; a ``__post_init__`` not marked :func:`checks_only`.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import types
from collections.abc import Callable
from typing import Any, ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")
PostInit = TypeVar("PostInit", bound=Callable[[Any], None])

_CHECKS_ONLY = "__checks_only__"
_INTERNAL = "_rm_"  # the generated function's own names
_MAKERS: dict[type, Callable[..., Any]] = {}


def checks_only(post_init: PostInit) -> PostInit:
    """Marks a ``__post_init__`` that only checks its record's fields and leaves values that pass as they are
    (the same objects): a maker may skip it for values its caller has made valid, so :func:`record_maker`
    accepts classes that have it."""
    setattr(post_init, _CHECKS_ONLY, True)
    return post_init


def record_maker(cls: Callable[P, R]) -> Callable[P, R]:
    """A function with ``cls``'s constructor signature that builds the record without ``__init__`` or
    ``__post_init__``: for values already valid (of the field types, and passing any checks of the class)."""
    if not isinstance(cls, type):
        raise TypeError(f"{cls!r} is not a class")
    fields = _fillable_fields(cls)
    maker: Callable[P, R] = _generate(cls, fields)
    _MAKERS[cls] = maker
    return maker


def record_slots(cls: type[R]) -> tuple[Callable[[], R], tuple[Callable[[R, Any], None], ...]]:
    """For a function that computes a record's values and builds it in its own body, where the call to a maker
    would be a measurable share of its cost: a factory of empty ``cls`` instances and the slot setters in field
    order (set every one), for the classes :func:`record_maker` accepts. The class gets a maker too, so the
    makers' test covers it."""
    record_maker(cls)
    blank: Callable[[], R] = functools.partial(object.__new__, cls)
    setters = tuple(_class_attribute(cls, f.name).__set__ for f in dataclasses.fields(cls))  # type: ignore[arg-type, attr-defined]
    return blank, setters


def makers() -> dict[type, Callable[..., Any]]:
    """Every class a maker has been made for so far in this process, with its maker."""
    return dict(_MAKERS)


def _fillable_fields(cls: type) -> tuple[dataclasses.Field[Any], ...]:
    """The fields in constructor order, or TypeError naming why ``cls`` cannot be built by slot stores."""
    name = cls.__qualname__
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{name} is not a dataclass")
    if not cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        raise TypeError(f"{name} is not frozen")
    if cls.__new__ is not object.__new__:
        raise TypeError(f"{name} has its own __new__")
    post_init = getattr(cls, "__post_init__", None)
    if post_init is not None and not getattr(post_init, _CHECKS_ONLY, False):
        raise TypeError(f"{name} has a __post_init__ that may derive or convert fields: build it through the "
                        "class, or mark the __post_init__ checks_only if it leaves valid values as they are")
    fields = dataclasses.fields(cls)
    for f in fields:
        _check_field(cls, f)
    params = list(inspect.signature(cls).parameters.values())
    if [p.name for p in params] != [f.name for f in fields]:  # an InitVar, or an __init__ of the class's own
        raise TypeError(f"{name}'s constructor takes {[p.name for p in params]}, its fields are "
                        f"{[f.name for f in fields]}")
    for p, f in zip(params, fields, strict=True):
        if p.default is not (inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default):
            raise TypeError(f"{name}.{f.name}: the constructor's default is not the field's")
    return fields


def _check_field(cls: type, f: dataclasses.Field[Any]) -> None:
    where = f"{cls.__qualname__}.{f.name}"
    if f.name.startswith(_INTERNAL):
        raise TypeError(f"{where}: the maker's own names start with {_INTERNAL!r}")
    if not f.init:
        raise TypeError(f"{where} is init=False: the constructor derives it")
    if f.kw_only:
        raise TypeError(f"{where} is keyword-only")
    if f.default_factory is not dataclasses.MISSING:
        raise TypeError(f"{where} has a default_factory")
    if not isinstance(_class_attribute(cls, f.name), types.MemberDescriptorType):
        raise TypeError(f"{where} is not a slot: make the class slots=True")


def _class_attribute(cls: type, name: str) -> object:
    for klass in cls.__mro__:
        if name in vars(klass):
            return vars(klass)[name]
    return None


def _generate(cls: type, fields: tuple[dataclasses.Field[Any], ...]) -> Any:
    """``make(<fields>)``: ``object.__new__`` and one slot store per field, each a global of its own namespace
    (the same bytecode as a module-level function over module globals)."""
    names: dict[str, Any] = {"_rm_new": object.__new__, "_rm_cls": cls}
    params, stores = [], []
    for i, f in enumerate(fields):
        names[f"_rm_set{i}"] = _class_attribute(cls, f.name).__set__  # type: ignore[attr-defined]
        if f.default is dataclasses.MISSING:
            params.append(f.name)
        else:
            names[f"_rm_default{i}"] = f.default
            params.append(f"{f.name}=_rm_default{i}")
        stores.append(f"    _rm_set{i}(_rm_record, {f.name})\n")
    source = (f"def make({', '.join(params)}):\n"
              f"    _rm_record = _rm_new(_rm_cls)\n"
              f"{''.join(stores)}"
              f"    return _rm_record\n")
    exec(compile(source, f"<record_maker {cls.__qualname__}>", "exec"), names)
    make = names.pop("make")
    make.__name__ = f"make_{cls.__name__}"
    make.__qualname__ = f"record_maker({cls.__qualname__})"
    make.__module__ = cls.__module__
    make.__doc__ = f"A {cls.__qualname__} from values already valid, without __init__ or __post_init__."
    return make
