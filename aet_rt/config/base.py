"""The base model every configuration section derives from: frozen, and unknown keys are refused by name."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict


class ConfigModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def over_defaults(cls: type[BaseModel], data: Any) -> Any:
    """For a ``mode="before"`` validator: a mapping given for a field whose default is a model is laid over that
    default, so ``tension: {rate_hz: 100}`` changes one value and keeps the default budget and priority."""
    if not isinstance(data, dict):
        return data
    merged = dict(data)
    for name, info in cls.model_fields.items():
        given = merged.get(name)
        if isinstance(given, dict) and isinstance(info.default, BaseModel):
            merged[name] = {**info.default.model_dump(exclude_unset=False), **given}
    return merged
