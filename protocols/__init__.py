"""Firmware-protocol layer of aet-rt: pure, synchronous, sans-I/O codecs.

Nothing here does I/O, reads a clock, uses asyncio or imports ``aet_rt``. Every stream parser follows the
contract in :mod:`protocols.stream`: ``feed(bytes)`` never raises, returns frames and keeps counters.
"""

from protocols.errors import DecodeError, EncodeError, ProtocolError
from protocols.stream import (
    ChecksumMismatch,
    Located,
    ParserCounters,
    Skipped,
    StreamEvent,
    Truncated,
)

__all__ = [
    "ChecksumMismatch",
    "DecodeError",
    "EncodeError",
    "Located",
    "ParserCounters",
    "ProtocolError",
    "Skipped",
    "StreamEvent",
    "Truncated",
]
