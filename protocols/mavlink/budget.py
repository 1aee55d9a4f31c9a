"""Wire-time arithmetic for a MAVLink serial link (8N1: 10 bits per byte)."""

from __future__ import annotations

from collections.abc import Mapping

from protocols.errors import EncodeError
from protocols.mavlink.dialect import frame_size

BITS_PER_BYTE = 10


def wire_time_s(message_name: str, baud: int, signed: bool = False) -> float:
    """Seconds the largest frame of a message occupies the line."""
    if baud <= 0:
        raise EncodeError("baud", baud, "must be positive")
    return frame_size(message_name, signed) * BITS_PER_BYTE / baud


def link_load(rates_hz: Mapping[str, float], baud: int, signed: bool = False) -> float:
    """Fraction of one direction of the link that streams of messages at these rates take (worst case sizes).

    Above 1.0 the link cannot carry them; MAVLink 2 payload truncation makes the real load at most this.
    """
    for name, rate in rates_hz.items():
        if rate < 0:
            raise EncodeError(f"rates_hz[{name}]", rate, "must be >= 0")
    return sum(rate * wire_time_s(name, baud, signed) for name, rate in rates_hz.items())
