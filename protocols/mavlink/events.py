"""Counters and stream events specific to MAVLink, beside the shared ones of :mod:`protocols.stream`."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from protocols.stream import ChecksumMismatch, Located, ParserCounters, Skipped, Truncated


@dataclass(slots=True)
class MavlinkCounters(ParserCounters):
    """:class:`ParserCounters` plus link health: lost packets from sequence gaps and signing refusals."""

    lost: int = 0
    signature_failures: int = 0
    replays: int = 0
    unsigned_refused: int = 0
    unknown_msgid: int = 0
    rejected: int = 0
    internal_errors: int = 0
    source_state: dict[int, list[int]] = field(default_factory=dict)
    """``system << 8 | component`` → [last seq, frames, lost]; the codec's hot path updates it in place."""

    def as_dict(self) -> dict[str, int]:
        return {f.name: int(getattr(self, f.name)) for f in fields(self) if f.name != "source_state"}

    def lost_by_source(self) -> dict[tuple[int, int], int]:
        """Packets lost (sequence gaps) per (system, component)."""
        return {(k >> 8, k & 0xFF): v[2] for k, v in sorted(self.source_state.items())}

    def sources(self) -> dict[str, dict[str, int]]:
        """Per (system, component) frames and lost packets, keyed ``"sys:comp"`` (JSON-ready)."""
        return {
            f"{k >> 8}:{k & 0xFF}": {"frames": v[1], "lost": v[2], "last_seq": v[0]}
            for k, v in sorted(self.source_state.items())
        }


@dataclass(frozen=True, slots=True)
class SignatureRejected:
    """A frame with a good CRC refused by the signing policy.

    ``reason``: ``unsigned``, ``bad_signature``, ``replay`` or ``stale_stream``.
    """

    offset: int
    raw: bytes
    msgid: int
    reason: str


@dataclass(frozen=True, slots=True)
class UnknownMessage:
    """A frame whose message id the dialect does not define: its CRC cannot be checked, so it is skipped."""

    offset: int
    raw: bytes
    msgid: int


@dataclass(frozen=True, slots=True)
class Rejected:
    """A frame pymavlink refused for another reason (e.g. unknown incompat flags)."""

    offset: int
    raw: bytes
    reason: str


MavlinkEvent = (
    Located[Any] | Skipped | ChecksumMismatch | Truncated | SignatureRejected | UnknownMessage | Rejected
)
