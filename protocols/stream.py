"""The contract shared by every stream parser in :mod:`protocols`.

A parser is a small state machine fed arbitrary byte chunks:

* ``feed(data) -> list[Frame]`` — the fast path. Never raises, whatever the input. Returns the complete frames
  found so far, in stream order; keeps a partial frame for the next call.
* ``feed_events(data) -> list[StreamEvent]`` — the same scan, but returning every event with its absolute byte
  offset in the stream: ``Located`` frames, ``Skipped`` resync garbage, ``ChecksumMismatch`` and ``Truncated``.
  Used by ``aet-decode`` and by tests; a parser is driven by one of the two methods, not both.
* ``flush() -> list[StreamEvent]`` — end of stream: report (and count) a trailing partial frame as ``Truncated``.
* ``counters`` — a :class:`ParserCounters`, updated by both paths identically.

Resynchronisation after garbage or a bad checksum slides one byte past the failed header, so at most the
damaged frame is lost and the next good frame is always found.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Generic, TypeVar

from protocols.records import record_maker

F = TypeVar("F")


@dataclass(slots=True)
class ParserCounters:
    """Running totals kept by every parser (mutable: the parser owns it)."""

    frames: int = 0
    checksum_errors: int = 0
    bytes_skipped: int = 0
    oversize: int = 0
    truncated: int = 0
    echoes: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: int(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True, slots=True)
class Located(Generic[F]):
    """A decoded frame and the stream offset of its first byte."""

    offset: int
    frame: F
    raw: bytes


@dataclass(frozen=True, slots=True)
class Skipped:
    """Bytes dropped while hunting for the next frame header."""

    offset: int
    raw: bytes


@dataclass(frozen=True, slots=True)
class ChecksumMismatch:
    """A frame whose header and length looked valid but whose checksum did not match."""

    offset: int
    raw: bytes
    expected: int
    received: int


@dataclass(frozen=True, slots=True)
class Oversize:
    """A header announcing a length no valid frame can have."""

    offset: int
    raw: bytes
    length: int


@dataclass(frozen=True, slots=True)
class Truncated:
    """A partial frame left in the buffer at end of stream."""

    offset: int
    raw: bytes


located = record_maker(Located)
"""``Located(offset, frame, raw)`` for a parser's hot path, from the values the parser has just checked."""


StreamEvent = Located[F] | Skipped | ChecksumMismatch | Oversize | Truncated
