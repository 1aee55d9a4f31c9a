"""The parts of an in-memory link's wire (see :mod:`aet_rt.transport.memory`): receive impairments with the
ready-made manipulators, one transmitter's occupancy, and the loop-wide heap of pending deliveries."""

from __future__ import annotations

import asyncio
import heapq
import itertools
import math
import random
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from aet_rt.transport.memory import MemoryEndpoint

# Turns one write into the chunks the receiver gets (Direction.manipulator); ready-made ones follow Direction.
Manipulator = Callable[[bytes], list[bytes]]
_EPS = 1e-9  # timers may fire this much before their deadline (asyncio clock resolution)
_heappush = heapq.heappush
_heappop = heapq.heappop
Payload = bytes | list[tuple[float, bytes]]  # a chunk, or a burst's chunks with their arrival instants


@dataclass(slots=True)
class Direction:
    """Impairments and statistics of one receiving side. Mutable: tests change it while the link runs."""

    latency_s: float = 0.0
    bit_error_rate: float = 0.0
    drop_probability: float = 0.0
    chunk_bytes: int | None = None  # deliver in pieces of at most this size (FIFO threshold, USB packet)
    manipulator: Manipulator | None = None
    rng: random.Random = field(default_factory=lambda: random.Random(0))
    dropped_chunks: int = 0
    corrupted_bits: int = 0
    lost_bytes: int = 0  # vanished: unplugged, or the receiver was not open

    @property
    def unimpaired(self) -> bool:
        """Nothing to draw, split or change: the bytes arrive as written, in one chunk."""
        return (
            self.manipulator is None
            and self.chunk_bytes is None
            and self.drop_probability <= 0.0
            and self.bit_error_rate <= 0.0
        )

    def set_manipulator(self, manipulator: Manipulator | None) -> None:
        self.manipulator = manipulator

    def shape(self, data: bytes) -> list[bytes]:
        """What the receiver gets from one write, chunk by chunk (before timing)."""
        chunks = self.manipulator(data) if self.manipulator is not None else [data]
        if self.chunk_bytes is not None:
            n = self.chunk_bytes
            chunks = [c[i : i + n] for c in chunks for i in range(0, len(c), n)]
        return [bytes(c) for c in chunks if c]

    def corrupt(self, chunk: bytes) -> bytes:
        """Flip each data bit with probability ``bit_error_rate`` (geometric skips: cheap at low rates)."""
        p = self.bit_error_rate
        if p <= 0.0:
            return chunk
        n_bits = 8 * len(chunk)
        out = bytearray(chunk)
        pos = self._skip(p)
        while pos < n_bits:
            out[pos >> 3] ^= 1 << (pos & 7)
            self.corrupted_bits += 1
            pos += 1 + self._skip(p)
        return bytes(out)

    def _skip(self, p: float) -> int:
        if p >= 1.0:
            return 0
        return int(math.log(1.0 - self.rng.random()) / math.log(1.0 - p))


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


class Deliveries:
    """Every pending memory-link delivery of one loop: a heap by (instant, write order), one timer per instant."""

    __slots__ = ("__weakref__", "_loop", "armed", "heap", "seq")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = weakref.ref(loop)  # weak: this is the value of a WeakKeyDictionary keyed by the loop
        self.heap: list[tuple[float, int, MemoryEndpoint, Payload]] = []
        self.armed: set[float] = set()
        self.seq = itertools.count()

    def push(self, due: float, receiver: MemoryEndpoint, chunk: Payload, size: int) -> None:
        _heappush(self.heap, (due, next(self.seq), receiver, chunk))
        receiver._pending_bytes += size
        if due not in self.armed:
            self.armed.add(due)
            self.loop.call_at(due, self._fire, due)

    @property
    def loop(self) -> asyncio.AbstractEventLoop:
        loop = self._loop()
        if loop is None:
            raise RuntimeError("memory-link deliveries outlived their event loop")
        return loop

    def _fire(self, due: float) -> None:
        self.armed.discard(due)
        heap, loop = self.heap, self.loop
        limit = loop.time() + _EPS
        # Chunks written by the receivers called here (an instant reply on a baud-less link) wait for their own
        # timer: delivery is never re-entrant, as with a reader task woken on the next loop iteration.
        stop = next(self.seq)
        while heap:
            due_at, seq, receiver, chunk = heap[0]
            if due_at > limit or seq >= stop:
                break
            _heappop(heap)
            receiver._deliver(chunk)
        if heap and heap[0][0] not in self.armed:  # a real loop's timer fired a hair early: come back for it
            self.armed.add(heap[0][0])
            loop.call_at(heap[0][0], self._fire, heap[0][0])


_SCHEDULERS: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, Deliveries] = weakref.WeakKeyDictionary()


def deliveries_on(loop: asyncio.AbstractEventLoop) -> Deliveries:
    found = _SCHEDULERS.get(loop)
    if found is None:
        found = _SCHEDULERS[loop] = Deliveries(loop)
    return found


class Wire:
    """One transmitter's (or the shared half-duplex medium's) occupancy."""

    __slots__ = ("busy_until",)

    def __init__(self) -> None:
        self.busy_until = -math.inf
