"""In-memory links: a wire between a host endpoint and one or more device endpoints, all on the running loop.

The model is a UART wire (pymodbus NullModem, ArduPilot ``SITL::SerialDevice``): a write occupies its
transmitter for ``len * bits_per_byte / baud`` seconds starting when the transmitter is free, so back-to-back
writes queue; each receiver gets the bytes when the last byte of each delivered chunk has crossed the wire, plus
its fixed latency. Delivery is scheduled with the running loop's ``call_at``/``time()`` only, so it is exact and
deterministic on a virtual-time loop. Order is kept per receiver by a FIFO, never by timer ties.

Impairments belong to the *receiving* side (:class:`Direction`): a manipulator (split / drop / corrupt), chunking,
latency, a bit-error rate and a chunk-drop probability from a seeded RNG. ``unplug()`` makes bytes vanish,
including those already on the wire.

Topology: the host hears every device; every device hears the host; devices do not hear each other (a bus
emulator serving several servos can share the one ``device`` endpoint, or each emulator can ``attach()`` its own).
``half_duplex`` puts all transmitters on one shared wire, which serialises them; collisions are not modelled.
``echo`` makes the host hear its own bytes, as a one-wire servo bus adapter does (through its own receive
impairments, interleaved in wire order with the replies). Closing one end does not close
the others (it is a wire, not a connection): a reader of the far end waits until its owner cancels or closes it.
"""

from __future__ import annotations

import asyncio
import itertools
import math
import random
import weakref
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from aet_rt.transport.base import LinkInfo, LinkKind
from aet_rt.transport.errors import OpenFailed, SpecError
from aet_rt.transport.link import LinkBase
from aet_rt.transport.spec import LinkSpec

Manipulator = Callable[[bytes], list[bytes]]

_EPS = 1e-9  # timers may fire this much before their deadline (asyncio clock resolution)
_NAMED: weakref.WeakValueDictionary[str, MemoryLink] = weakref.WeakValueDictionary()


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


class _Wire:
    """One transmitter's (or the shared half-duplex medium's) occupancy."""

    __slots__ = ("busy_until",)

    def __init__(self) -> None:
        self.busy_until = -math.inf


class MemoryEndpoint(LinkBase):
    """One end of a :class:`MemoryLink`; a :class:`ByteStream`."""

    def __init__(self, link: MemoryLink, role: str, *, echo: bool = False) -> None:
        info = LinkInfo(
            f"memory:{link.name}/{role}",
            LinkKind.MEMORY,
            baud=link.baud,
            half_duplex=link.half_duplex,
            bits_per_byte=link.bits_per_byte,
        )
        super().__init__(info, rx_limit=link.rx_limit)
        self.role = role
        self.rx = Direction(rng=random.Random(f"{link.seed}:{role}"))
        self.echo = echo
        self.plugged = True
        self._link = link
        self._wire = _Wire()
        self._queue: deque[tuple[float, bytes]] = deque()
        self._last_due = -math.inf
        self._timer: asyncio.TimerHandle | None = None

    async def _open_impl(self) -> None:
        return None

    def _send(self, data: bytes) -> None:
        self._link._transmit(self, data)

    def _abort_impl(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self.rx.lost_bytes += sum(len(c) for _, c in self._queue)
        self._queue.clear()

    def _receive(self, data: bytes, start: float, byte_time: float, loop: asyncio.AbstractEventLoop) -> None:
        if not self.is_open:
            self.rx.lost_bytes += len(data)
            return
        sent = 0
        for chunk in self.rx.shape(data):
            sent += len(chunk)
            due = max(start + sent * byte_time + self.rx.latency_s, self._last_due)
            if self.rx.drop_probability > 0.0 and self.rx.rng.random() < self.rx.drop_probability:
                self.rx.dropped_chunks += 1
                continue
            self._last_due = due
            self._queue.append((due, self.rx.corrupt(chunk)))
        self._arm(loop)

    def _arm(self, loop: asyncio.AbstractEventLoop) -> None:
        if self._timer is None and self._queue:
            self._timer = loop.call_at(self._queue[0][0], self._pump, loop)

    def _pump(self, loop: asyncio.AbstractEventLoop) -> None:
        self._timer = None
        now = loop.time()
        while self._queue and self._queue[0][0] <= now + _EPS:
            _, chunk = self._queue.popleft()
            if self.plugged and self._link.plugged and self.is_open:
                self._rx.feed(chunk)
            else:
                self.rx.lost_bytes += len(chunk)
        self._arm(loop)


class MemoryLink:
    """A wire with a ``host`` endpoint and a ``device`` endpoint (more with :meth:`attach`).

    ``baud`` None means no wire time (instant delivery on the next loop iteration). ``to_device`` and ``to_host``
    are the :class:`Direction` impairments of the two ends of a point-to-point link.
    """

    def __init__(
        self,
        name: str = "memory",
        baud: int | None = None,
        *,
        half_duplex: bool = False,
        echo: bool = False,
        bits_per_byte: int = 10,
        seed: int = 0,
        rx_limit: int = 1 << 20,
    ) -> None:
        self.name = name
        self.baud = baud
        self.half_duplex = half_duplex
        self.bits_per_byte = bits_per_byte
        self.seed = seed
        self.rx_limit = rx_limit
        self.plugged = True
        self._shared_wire = _Wire()
        self.host = MemoryEndpoint(self, "host", echo=echo)
        self.devices: list[MemoryEndpoint] = [MemoryEndpoint(self, "device")]
        previous = _NAMED.get(name)
        if previous is not None and any(e.is_open for e in (previous.host, *previous.devices)):
            raise ValueError(f"a memory link named {name!r} is open; close it or pick another name")
        _NAMED[name] = self

    @classmethod
    def lookup(cls, name: str) -> MemoryLink | None:
        """The live link registered under ``name`` (what ``open_link("memory:NAME")`` connects to)."""
        return _NAMED.get(name)

    @property
    def device(self) -> MemoryEndpoint:
        return self.devices[0]

    @property
    def to_device(self) -> Direction:
        return self.device.rx

    @property
    def to_host(self) -> Direction:
        return self.host.rx

    @property
    def byte_time(self) -> float:
        return 0.0 if self.baud is None else self.bits_per_byte / self.baud

    def attach(self, role: str) -> MemoryEndpoint:
        """Another device-side endpoint on the same bus (it hears the host; the host hears it). Attached after
        :meth:`open`, it must be opened by its user."""
        endpoint = MemoryEndpoint(self, role)
        self.devices.append(endpoint)
        return endpoint

    def unplug(self) -> None:
        """Link loss: every byte written or still on the wire vanishes until :meth:`replug`."""
        self.plugged = False

    def replug(self) -> None:
        self.plugged = True

    async def open(self) -> MemoryLink:
        for endpoint in (self.host, *self.devices):
            await endpoint.open()
        return self

    async def close(self) -> None:
        for endpoint in (self.host, *self.devices):
            await endpoint.close()

    def _transmit(self, sender: MemoryEndpoint, data: bytes) -> None:
        if not (self.plugged and sender.plugged):
            sender.counters.tx_dropped_bytes += len(data)
            return
        loop = asyncio.get_running_loop()
        wire = self._shared_wire if self.half_duplex else sender._wire
        byte_time = self.byte_time
        start = max(loop.time(), wire.busy_until)
        wire.busy_until = start + len(data) * byte_time
        receivers = self.devices if sender is self.host else [self.host]
        if sender.echo:
            receivers = [*receivers, sender]
        for receiver in receivers:
            receiver._receive(data, start, byte_time, loop)


# --- ready-made manipulators ------------------------------------------------------------------------------------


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


def memory_from_spec(spec: LinkSpec) -> MemoryEndpoint:
    """Backend factory for ``memory:NAME``: the host end of the live link of that name."""
    link = MemoryLink.lookup(spec.path)
    if link is None:
        raise OpenFailed(spec.text, f"no memory link named {spec.path!r} exists (the emulator creates it)")
    if spec.baud is not None and spec.baud != link.baud:
        raise SpecError(spec.text, str(spec.baud), f"memory link {spec.path!r} runs at {link.baud} baud")
    return link.host
