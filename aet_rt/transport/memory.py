"""In-memory links: a wire between a host endpoint and one or more device endpoints, all on the running loop.

The model is a UART wire (pymodbus NullModem, ArduPilot ``SITL::SerialDevice``): a write occupies its
transmitter for ``len * bits_per_byte / baud`` seconds starting when the transmitter is free, so back-to-back
writes queue; each receiver gets the bytes when the last byte of each delivered chunk has crossed the wire, plus
its fixed latency. Delivery is scheduled with the running loop's ``call_at``/``time()`` only, so it is exact and
deterministic on a virtual-time loop. All memory links of one loop share one delivery heap ordered by (arrival
instant, write order) with one loop timer per distinct instant: chunks landing at the same instant (an echo and
the device's copy, three IMUs streaming in step) cost one callback, and order is kept by the heap, never by timer
ties. :meth:`MemoryEndpoint.write_at` puts bytes on the wire at a later instant without a timer of the writer's
own (an emulator's reply after its return delay), and :meth:`MemoryEndpoint.deliver_to` hands arriving chunks to
a callback at their arrival instant instead of waking a reader task (the emulators' side).

Impairments belong to the *receiving* side (:class:`Direction`): a manipulator (split / drop / corrupt, see
:mod:`aet_rt.transport.manipulators`), chunking, latency, a bit-error rate and a chunk-drop probability from a
seeded RNG. ``unplug()`` makes bytes vanish, including those already on the wire.

Topology: the host hears every device; every device hears the host; devices do not hear each other (a bus
emulator serving several servos can share the one ``device`` endpoint, or each emulator can ``attach()`` its own).
``half_duplex`` puts all transmitters on one shared wire, which serialises them; collisions are not modelled.
``echo`` makes the host hear its own bytes, as a one-wire servo bus adapter does (through its own receive
impairments, interleaved in wire order with the replies). Closing one end does not close
the others (it is a wire, not a connection): a reader of the far end waits until its owner cancels or closes it.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import math
import random
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field

from aet_rt.transport.base import LinkInfo, LinkKind
from aet_rt.transport.errors import OpenFailed, SpecError
from aet_rt.transport.link import LinkBase, _Phase
from aet_rt.transport.manipulators import Manipulator
from aet_rt.transport.spec import LinkSpec

_EPS = 1e-9  # timers may fire this much before their deadline (asyncio clock resolution)
_OPEN = _Phase.OPEN
_heappush = heapq.heappush
_heappop = heapq.heappop
_NAMED: weakref.WeakValueDictionary[str, MemoryLink] = weakref.WeakValueDictionary()
Receiver = Callable[[bytes], None]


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


class _Deliveries:
    """Every pending memory-link delivery of one loop: a heap by (instant, write order), one timer per instant."""

    __slots__ = ("__weakref__", "_loop", "armed", "heap", "seq")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = weakref.ref(loop)  # weak: this is the value of a WeakKeyDictionary keyed by the loop
        self.heap: list[tuple[float, int, MemoryEndpoint, bytes]] = []
        self.armed: set[float] = set()
        self.seq = itertools.count()

    def push(self, due: float, receiver: MemoryEndpoint, chunk: bytes) -> None:
        _heappush(self.heap, (due, next(self.seq), receiver, chunk))
        receiver._pending_bytes += len(chunk)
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


_SCHEDULERS: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, _Deliveries] = weakref.WeakKeyDictionary()


def _deliveries(loop: asyncio.AbstractEventLoop) -> _Deliveries:
    found = _SCHEDULERS.get(loop)
    if found is None:
        found = _SCHEDULERS[loop] = _Deliveries(loop)
    return found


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
        self._last_due = -math.inf
        self._pending_bytes = 0  # queued for this receiver in the loop's delivery heap
        self._receiver: Receiver | None = None
        self._receiver_done: asyncio.Future[None] | None = None

    async def _open_impl(self) -> None:
        return None

    def write(self, data: bytes) -> None:
        """:meth:`LinkBase.write` with its checks inlined for an open endpoint and ``bytes`` (the per-frame path of
        every emulator and driver on a memory link); anything else takes the general path."""
        if type(data) is not bytes or self._phase is not _OPEN or self._lost_reason is not None:
            super().write(data)
            return
        if data:
            counters = self._counters
            counters.bytes_tx += len(data)
            counters.chunks_tx += 1
            self._link._transmit(self, data, None)

    def _send(self, data: bytes) -> None:
        self._link._transmit(self, data, None)

    def write_at(self, when: float, data: bytes) -> None:
        """:meth:`write`, but the bytes start on the wire at loop time ``when`` (or once the transmitter is free;
        a past ``when`` means now). The wire is reserved now: a later write queues behind these bytes."""
        if type(data) is not bytes or self._phase is not _OPEN or self._lost_reason is not None:  # else: checked
            if not isinstance(data, bytes | bytearray | memoryview):
                raise TypeError(f"{self.name}: write_at() takes bytes, not {type(data).__name__}")
            self._check_writable()
            data = bytes(data)
        if not data:
            return
        counters = self._counters
        counters.bytes_tx += len(data)
        counters.chunks_tx += 1
        self._link._transmit(self, data, when)

    async def deliver_to(self, receiver: Receiver) -> None:
        """Hand every chunk this endpoint receives to ``receiver(chunk)`` at its arrival instant (no reader task)
        until the endpoint closes or the caller is cancelled; bytes already buffered go first. An exception from
        ``receiver`` ends the delivery and is raised here."""
        if self._receiver is not None:
            raise RuntimeError(f"{self.name}: already delivering to a receiver")
        self._check_writable()
        buffered = self._rx.buffered
        if buffered:
            receiver(await self._rx.read(buffered))
        done = self._receiver_done = asyncio.get_running_loop().create_future()
        self._receiver = receiver
        try:
            await done
        finally:
            self._receiver = self._receiver_done = None

    def _abort_impl(self) -> None:
        self.rx.lost_bytes += self._pending_bytes  # its chunks still in the heap are dropped when they come due
        self._pending_bytes = 0
        if self._receiver_done is not None and not self._receiver_done.done():
            self._receiver_done.set_result(None)

    def _receive(self, data: bytes, start: float, byte_time: float, deliveries: _Deliveries) -> None:
        if self._phase is not _OPEN or self._lost_reason is not None:  # not is_open
            self.rx.lost_bytes += len(data)
            return
        rx = self.rx
        if (
            rx.manipulator is None
            and rx.chunk_bytes is None
            and rx.drop_probability <= 0.0
            and rx.bit_error_rate <= 0.0
        ):
            due = start + len(data) * byte_time + rx.latency_s  # the unimpaired wire: one chunk, no draws
            if due < self._last_due:
                due = self._last_due
            self._last_due = due
            # deliveries.push(due, self, data), inlined: this runs for every chunk of every memory link
            _heappush(deliveries.heap, (due, next(deliveries.seq), self, data))
            self._pending_bytes += len(data)
            armed = deliveries.armed
            if due not in armed:
                armed.add(due)
                deliveries.loop.call_at(due, deliveries._fire, due)
            return
        sent = 0
        for chunk in rx.shape(data):
            sent += len(chunk)
            due = max(start + sent * byte_time + rx.latency_s, self._last_due)
            if rx.drop_probability > 0.0 and rx.rng.random() < rx.drop_probability:
                rx.dropped_chunks += 1
                continue
            self._last_due = due
            deliveries.push(due, self, rx.corrupt(chunk))

    def _deliver(self, chunk: bytes) -> None:
        if self._phase is not _OPEN or self._lost_reason is not None:  # not is_open
            return  # closed: counted as lost when it closed
        self._pending_bytes -= len(chunk)
        if not (self.plugged and self._link.plugged):
            self.rx.lost_bytes += len(chunk)
        elif self._receiver is not None:
            counters = self.counters
            counters.bytes_rx += len(chunk)
            counters.chunks_rx += 1
            try:
                self._receiver(chunk)
            except Exception as exc:  # handed to the awaiting deliver_to()
                done, self._receiver = self._receiver_done, None
                if done is not None and not done.done():
                    done.set_exception(exc)
        else:
            self._rx.feed(chunk)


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
        self._deliveries: _Deliveries | None = None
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

    def _transmit(self, sender: MemoryEndpoint, data: bytes, at: float | None) -> None:
        if not (self.plugged and sender.plugged):
            sender.counters.tx_dropped_bytes += len(data)
            return
        loop = asyncio.get_running_loop()
        wire = self._shared_wire if self.half_duplex else sender._wire
        baud = self.baud
        byte_time = 0.0 if baud is None else self.bits_per_byte / baud  # self.byte_time, inlined
        now = loop.time()
        start = now if at is None or at < now else at
        if wire.busy_until > start:
            start = wire.busy_until
        wire.busy_until = start + len(data) * byte_time
        deliveries = self._deliveries
        if deliveries is None or deliveries._loop() is not loop:
            deliveries = self._deliveries = _deliveries(loop)
        if sender is self.host:
            for receiver in self.devices:
                receiver._receive(data, start, byte_time, deliveries)
        else:
            self.host._receive(data, start, byte_time, deliveries)
        if sender.echo:
            sender._receive(data, start, byte_time, deliveries)


def memory_from_spec(spec: LinkSpec) -> MemoryEndpoint:
    """Backend factory for ``memory:NAME``: the host end of the live link of that name."""
    link = MemoryLink.lookup(spec.path)
    if link is None:
        raise OpenFailed(spec.text, f"no memory link named {spec.path!r} exists (the emulator creates it)")
    if spec.baud is not None and spec.baud != link.baud:
        raise SpecError(spec.text, str(spec.baud), f"memory link {spec.path!r} runs at {link.baud} baud")
    return link.host
