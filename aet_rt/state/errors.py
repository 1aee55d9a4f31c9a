"""Errors of the state layer: ownership violations and ill-formed values, each naming the field."""

from __future__ import annotations


class StateError(Exception):
    """Base of every state error."""


class WriterConflict(StateError):
    """A writer tried to claim a field another writer already owns (one writer per field)."""

    def __init__(self, field: str, owner: str, claimant: str) -> None:
        self.field = field
        self.owner = owner
        self.claimant = claimant
        super().__init__(f"{field}: owned by {owner!r}, {claimant!r} may not claim it")


class NotOwner(StateError, PermissionError):
    """A write from a writer that does not own the field (or a field nobody claimed)."""

    def __init__(self, field: str, writer: str, owner: str | None) -> None:
        self.field = field
        self.writer = writer
        self.owner = owner
        holder = "nobody has claimed it" if owner is None else f"it belongs to {owner!r}"
        super().__init__(f"{field}: {writer!r} may not write it: {holder}")


class UnknownField(StateError, KeyError):
    """A field that is not in the catalogue of this state (e.g. servo index out of range)."""

    def __init__(self, field: str) -> None:
        self.field = field
        super().__init__(f"{field}: no such state field")

    def __str__(self) -> str:
        return str(self.args[0])


class FieldValueError(StateError, ValueError):
    """A value of the wrong type or shape for its field."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")
