"""Building MAVLink messages from field values, and naming the bad field when packing fails."""

from __future__ import annotations

import struct
from typing import Any

from protocols.errors import EncodeError
from protocols.mavlink.dialect import message_class


def _field_format(msg: Any, index: int) -> tuple[str, int]:
    """struct format char and array length of the ``index``-th field in wire order."""
    return chr(msg.native_format[index + 1]), int(msg.array_lengths[index])


def _check_field(msg: Any, index: int, name: str) -> None:
    char, count = _field_format(msg, index)
    value = getattr(msg, f"_{name}_raw", None)
    if value is None:
        value = getattr(msg, name)
    if char == "c":
        struct.pack(f"<{max(count, 1)}s", value)
    elif count:
        items = list(value)
        if len(items) != count:
            raise ValueError(f"needs {count} elements, got {len(items)}")
        struct.pack(f"<{count}{char}", *items)
    else:
        struct.pack(f"<{char}", value)


_TEXT_FIELDS: dict[type, tuple[tuple[str, int], ...]] = {}


def _text_fields(cls: type) -> tuple[tuple[str, int], ...]:
    cached = _TEXT_FIELDS.get(cls)
    if cached is None:
        formats = cls.native_format[1:]  # type: ignore[attr-defined]
        lengths = cls.array_lengths  # type: ignore[attr-defined]
        names = cls.ordered_fieldnames  # type: ignore[attr-defined]
        cached = tuple((n, max(1, int(k))) for n, f, k in zip(names, formats, lengths, strict=False) if f == ord("c"))
        _TEXT_FIELDS[cls] = cached
    return cached


def has_text_fields(cls: type) -> bool:
    """Whether messages of ``cls`` have a ``char[N]`` field (what :func:`check_text_fields` looks at)."""
    return bool(_text_fields(cls))


def check_text_fields(msg: Any) -> None:
    """Refuse text longer than its ``char[N]`` field: pymavlink (struct) would cut it silently."""
    for name, size in _text_fields(type(msg)):
        value = getattr(msg, f"_{name}_raw", None)
        if isinstance(value, bytes | bytearray) and len(value) > size:
            raise EncodeError(f"{msg.msgname}.{name}", value, f"char[{size}] holds at most {size} bytes")


def encode_error(msg: Any, exc: BaseException) -> EncodeError:
    """Translate a pymavlink packing failure into an :class:`EncodeError` naming the field."""
    types = dict(zip(msg.fieldnames, msg.fieldtypes, strict=False))
    for index, name in enumerate(msg.ordered_fieldnames):
        try:
            _check_field(msg, index, name)
        except Exception as field_exc:
            value = getattr(msg, name, None)
            return EncodeError(f"{msg.msgname}.{name}", value, f"{types.get(name, '?')}: {field_exc}")
    return EncodeError(str(msg.msgname), None, str(exc))


def build_message(message_name: str, **fields: Any) -> Any:
    """A pymavlink message from field values; ``str`` is accepted for ``char[]`` fields.

    Raises :class:`EncodeError` naming the message when a field is missing or unknown.
    """
    cls = message_class(message_name)
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=False))
    unknown = sorted(set(fields) - set(types))
    if unknown:
        raise EncodeError(f"{message_name}.{unknown[0]}", fields[unknown[0]], "no such field")
    values = {k: v.encode("ascii") if isinstance(v, str) and types[k] == "char" else v for k, v in fields.items()}
    try:
        return cls(**values)
    except TypeError as exc:
        raise EncodeError(message_name, sorted(fields), str(exc)) from exc
    except (UnicodeError, AttributeError) as exc:
        raise EncodeError(message_name, sorted(fields), f"char fields take ASCII text: {exc}") from exc
