"""Ready-made manipulators of a memory link's receiving side (:attr:`Direction.manipulator
<aet_rt.transport.memory_wire.Direction>`): each turns one write into the chunks the receiver gets."""

from __future__ import annotations

import itertools
from collections.abc import Callable

Manipulator = Callable[[bytes], list[bytes]]


def split_every(n: int) -> Manipulator:
    """Deliver each write in pieces of ``n`` bytes (``split_every(1)``: byte by byte)."""
    if n < 1:
        raise ValueError(f"split size must be >= 1, got {n}")
    return lambda data: [data[i : i + n] for i in range(0, len(data), n)]


def split_at(*offsets: int) -> Manipulator:
    """Cut each write at the given offsets (out-of-range offsets are ignored)."""

    def manipulate(data: bytes) -> list[bytes]:
        cuts = [0, *sorted(o for o in offsets if 0 < o < len(data)), len(data)]
        return [data[a:b] for a, b in itertools.pairwise(cuts)]

    return manipulate


def flip_bit(offset: int, bit: int = 0) -> Manipulator:
    """Corrupt one bit of byte ``offset`` of every write long enough to have it."""

    def manipulate(data: bytes) -> list[bytes]:
        if offset >= len(data):
            return [data]
        out = bytearray(data)
        out[offset] ^= 1 << bit
        return [bytes(out)]

    return manipulate


def drop_all(data: bytes) -> list[bytes]:
    """Everything vanishes (a receiver that hears nothing)."""
    return []
