"""JSON schemas of the recorder's own channels: one per state record type, made from the record's fields, and
those of the events. Foxglove's well-known types (``foxglove.Log``, ``foxglove.PoseInFrame``) come from its SDK."""

from __future__ import annotations

import dataclasses
import enum
import typing
from collections.abc import Mapping
from typing import Any

_NUMBER = {"type": ["number", "null"]}  # orjson writes NaN and ±inf as null


def _of(annotation: Any) -> dict[str, Any]:
    origin = typing.get_origin(annotation)
    if annotation is bool:
        return {"type": "boolean"}
    if annotation is int:
        return {"type": "integer"}
    if annotation is float:
        return dict(_NUMBER)
    if annotation is str:
        return {"type": "string"}
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return {"enum": [member.value for member in annotation]}
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        return {"anyOf": [_of(arg) for arg in typing.get_args(annotation)]}
    if annotation is type(None):
        return {"type": "null"}
    if origin in (Mapping, dict) or origin is getattr(typing, "Mapping", None):
        return {"type": "object", "additionalProperties": _of(typing.get_args(annotation)[1])}
    if dataclasses.is_dataclass(annotation):
        return _record(annotation)
    return {"type": "array", "items": {"anyOf": [_NUMBER, {"type": "array"}]}}  # numpy arrays, row by row


def _record(kind: Any) -> dict[str, Any]:
    hints = typing.get_type_hints(kind)
    return {"type": "object", "title": kind.__name__,
            "properties": {f.name: _of(hints[f.name]) for f in dataclasses.fields(kind)}}


_STATE: dict[type, dict[str, Any]] = {}


def state_schema(kind: type) -> dict[str, Any]:
    """``{stamp, valid, value}`` of one state field whose value is a ``kind`` record (or an enum)."""
    schema = _STATE.get(kind)
    if schema is None:
        schema = _STATE[kind] = _state(kind)
    return schema


def _state(kind: type) -> dict[str, Any]:
    value = _of(kind) if not dataclasses.is_dataclass(kind) else _record(kind)
    return {"type": "object", "title": f"aet.state.{kind.__name__}",
            "properties": {"stamp": {**_NUMBER, "description": "clock time the value refers to (s)"},
                           "valid": {"type": "boolean"}, "value": value}}


MODE_SCHEMA: dict[str, Any] = {
    "type": "object", "title": "aet.ModeEvent",
    "properties": {"event": {"type": "string"}, "source": {"type": "string"}, "reason": {"type": "string"},
                   "outcome": {"enum": ["transition", "refused", "no_change"]},
                   "vehicle_from": {"type": "string"}, "arm_from": {"type": "string"},
                   "vehicle_to": {"type": "string"}, "arm_to": {"type": "string"}},
}
OPERATOR_SCHEMA: dict[str, Any] = {
    "type": "object", "title": "aet.OperatorExchange",
    "properties": {"line": {"type": "string"}, "reply": {"type": "string"}, "valid": {"type": "boolean"}},
}
SCHEDULER_SCHEMA: dict[str, Any] = {"type": "object", "title": "aet.SchedulerSnapshot",
                                    "description": "aet_rt.runtime.scheduler_stats.SchedulerSnapshot, as JSON"}
