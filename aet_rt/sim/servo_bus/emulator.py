"""The emulated STS servo bus: several :class:`ServoEmulator` firmwares on one half-duplex wire, served on a link.

Timing (what a driver sees): a reply starts ``return delay`` (register 7 × 2 µs, plus any injected lateness)
after the request's last byte, and after the previous reply on the bus has ended; its bytes then take their wire
time. SYNC_READ replies go out in request order, each after the previous one (a reply lost to the drop fault
still uses its slot; an absent, unplugged or restarting servo has none — how real firmware times a missing
predecessor is not documented). On a :class:`MemoryLink` the link models the wire time (the host's bytes are handed
over at their arrival instant, the replies put on the wire at their start instants: no task wake-up or timer per
frame); on a pty (``pace=True``) the emulator writes each reply when its last byte would have crossed the wire, and
writes the host's bytes back itself if the bus is configured to echo.

A servo whose baud register differs from the link's rate hears the host's bytes resampled at its own rate
(:func:`aet_rt.sim.uart.resample`) and its replies reach the host resampled the other way: deterministic garbage.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from aet_rt.sim.servo_bus.memory import save_image
from aet_rt.sim.servo_bus.servo import ServoEmulator, bauds, listening, servos_by_id
from aet_rt.sim.uart import resample
from aet_rt.transport.base import ByteStream
from aet_rt.transport.errors import LinkClosed
from aet_rt.transport.memory import MemoryEndpoint
from protocols.sts.packets import BROADCAST_ID, Instruction, InstructionPacket
from protocols.sts.parser import HostParser


@dataclass(slots=True)
class BusCounters:
    bytes_rx: int = 0
    packets: int = 0
    replies: int = 0
    dropped_replies: int = 0
    corrupted_replies: int = 0
    late_replies: int = 0


# A reply due from one servo: (servo, frame or None when no reply is due, the rate the servo heard the request at —
# a reply to a baud change still goes out at the old one). A plain tuple: six are made per 500 Hz SYNC_READ.
_Pending = tuple[ServoEmulator, bytes | None, int]
_SYNC_WRITE, _SYNC_READ = Instruction.SYNC_WRITE, Instruction.SYNC_READ  # an Enum member lookup is slow (1 kHz)


@dataclass(slots=True)
class _Timeline:
    """When the emulated wire is next free for a reply, and when the host's request ended."""

    tx_free: float = -1.0
    rx_end: float = -1.0
    handles: list[asyncio.TimerHandle] = field(default_factory=list)


class StsBusEmulator:
    """Serves the servos on the device end of ``link`` until cancelled or the link closes."""

    def __init__(
        self,
        link: ByteStream,
        servos: Iterable[ServoEmulator],
        *,
        baud: int | None = None,
        pace: bool = False,
        echo: bool = False,
    ) -> None:
        self.link = link
        self.servos = list(servos)
        rate = baud if baud is not None else link.info.baud
        if rate is None:
            raise ValueError("the STS bus emulator needs a baud rate (the link has none)")
        self.baud = rate
        self.byte_time = link.info.bits_per_byte / rate
        self.pace = pace
        self.echo = echo
        self.counters = BusCounters()
        self._parsers: dict[int, HostParser] = {}
        self._time = _Timeline()
        # a memory link times the replies itself: they go onto its wire at their start instants, without a timer
        self._wire: MemoryEndpoint | None = link if isinstance(link, MemoryEndpoint) and not pace else None

    def servo(self, servo_id: int) -> ServoEmulator:
        for s in self.servos:
            if s.servo_id == servo_id:
                return s
        raise KeyError(servo_id)

    def save_eeprom(self, directory: Path) -> list[Path]:
        """Write every servo's saved EEPROM image to ``directory/servo_<id>.json`` (what a restart would keep)."""
        paths = []
        for servo in self.servos:
            path = directory / f"servo_{servo.servo_id}.json"
            save_image(path, servo.memory.saved)
            paths.append(path)
        return paths

    async def serve(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            if self._wire is not None:
                with contextlib.suppress(LinkClosed):
                    await self._wire.deliver_to(lambda data: self._heard(data, loop.time()))
                return
            while True:
                try:
                    data = await self.link.read(4096)
                except LinkClosed:
                    return
                self._heard(data, loop.time())
        finally:
            for handle in self._time.handles:
                handle.cancel()
            self._time.handles.clear()

    def _heard(self, data: bytes, now: float) -> None:
        if self.echo:
            self.link.write(data)
        self.receive(data, now)

    def receive(self, data: bytes, now: float) -> None:
        """Bytes from the host that arrived at ``now`` (the end of their last byte on a memory link)."""
        self.counters.bytes_rx += len(data)
        end = now
        if self.pace:  # a pty delivers at once: the bytes would still be on the wire for their wire time
            end = max(now, self._time.rx_end) + len(data) * self.byte_time
        self._time.rx_end = end
        rates = bauds(self.servos)
        for baud in sorted(rates) if len(rates) > 1 else rates:
            if baud <= 0:  # a baud code outside the table: that servo's UART hears nothing we can model
                continue
            parser = self._parsers.get(baud)
            if parser is None:
                parser = self._parsers[baud] = HostParser()
            for packet in parser.feed(resample(data, self.baud, baud)):
                self.counters.packets += 1
                self._dispatch(packet, baud, end)

    # -- dispatch ----------------------------------------------------------------------------------------------
    def _group(self, baud: int, now: float) -> list[ServoEmulator]:
        return listening(self.servos, baud, now)

    def _dispatch(self, packet: InstructionPacket, baud: int, end: float) -> None:
        servos = self._group(baud, end)
        inst = packet.instruction
        if packet.servo_id == BROADCAST_ID and inst is _SYNC_WRITE:
            self._sync_write(packet.params, servos)
        elif packet.servo_id == BROADCAST_ID and inst is _SYNC_READ:
            self._sync_read(packet.params, servos, end, baud)
        elif packet.servo_id == BROADCAST_ID:
            replies = [(s, s.handle(packet, end), baud) for s in servos]
            self._schedule([r for r in replies if r[1] is not None], end)
        else:
            target = [s for s in servos if s.servo_id == packet.servo_id]
            replies = [(s, s.handle(packet, end), baud) for s in target]
            self._schedule([r for r in replies if r[1] is not None], end)

    def _sync_write(self, params: bytes, servos: list[ServoEmulator]) -> None:
        if len(params) < 2 or params[1] == 0:
            return
        address, length = params[0], params[1]
        by_id = servos_by_id(servos)
        body = bytes(params[2:])  # bytes: its slices below are the servos' data
        for k in range(0, len(body) - length, length + 1):
            servo = by_id.get(body[k])
            if servo is not None:
                servo.sync_write(address, body[k + 1 : k + 1 + length])

    def _sync_read(self, params: bytes, servos: list[ServoEmulator], end: float, baud: int) -> None:
        if len(params) < 3:
            return
        address, length = params[0], params[1]
        by_id = servos_by_id(servos)
        replies = []
        for servo_id in params[2:]:
            servo = by_id.get(servo_id)
            if servo is not None:
                replies.append((servo, servo.sync_read(address, length, end), baud))
        self._schedule(replies, end, burst=True)

    # -- timing and faults -------------------------------------------------------------------------------------
    def _schedule(self, replies: list[_Pending], end: float, *, burst: bool = False) -> None:
        """Put the replies on the wire. ``burst`` (a sync read's replies, in request order): on a memory link, the
        leading run of intact, on-time replies at the bus's baud goes in one write_burst, which the host's driver
        takes in one callback; from the first reply a fault touched on, each goes on its own. So a burst only
        holds replies the host waits for, each arriving before its deadline: taking them together is exact."""
        loop = asyncio.get_running_loop()
        t = max(end, self._time.tx_free)
        wire_link, baud, byte_time = self._wire, self.baud, self.byte_time
        run: list[tuple[float, bytes]] = []
        for servo, frame, heard_baud in replies:
            if frame is None:
                continue
            f = servo.faults
            late = self._lateness(servo) if f.late_reply_probability > 0.0 else 0.0
            start = t + servo.return_delay_s + late
            wire = len(frame) * byte_time * baud / heard_baud  # sent at the servo's own rate
            t = start + wire
            sent = frame
            if f.drop_reply_probability > 0.0 or f.corrupt_reply_probability > 0.0:
                impaired = self._impair(servo, frame)
                if impaired is None:
                    burst = False
                    continue
                sent = impaired
            if heard_baud != baud:
                sent = resample(sent, heard_baud, baud)
            self.counters.replies += 1
            if wire_link is not None:
                burst = burst and late == 0.0 and sent is frame
                if burst:
                    run.append((start, sent))
                else:
                    self._write_run(run)
                    self._write_at(start, sent)  # the link reserves the wire: no timer per reply
                continue
            at = start + wire if self.pace else start
            self._time.handles.append(loop.call_at(at, self._send, sent))
        self._write_run(run)
        self._time.tx_free = t
        if self._time.handles:
            self._time.handles = [h for h in self._time.handles if not h.cancelled() and h.when() >= loop.time()]

    def _write_run(self, run: list[tuple[float, bytes]]) -> None:
        if run and self._wire is not None:
            with contextlib.suppress(LinkClosed):
                self._wire.write_burst(run)  # one delivery to a host that listens for bursts
            run.clear()

    def _write_at(self, start: float, frame: bytes) -> None:
        assert self._wire is not None
        # not contextlib.suppress: a context manager per reply cost more than the write
        try:  # noqa: SIM105
            self._wire.write_at(start, frame)
        except LinkClosed:
            pass

    def _send(self, frame: bytes) -> None:
        if frame:
            with contextlib.suppress(LinkClosed):
                self.link.write(frame)

    def _lateness(self, servo: ServoEmulator) -> float:
        f = servo.faults
        if f.late_reply_probability > 0.0 and servo.rng.random() < f.late_reply_probability:
            servo.counters["late"] += 1
            self.counters.late_replies += 1
            return f.late_reply_s
        return 0.0

    def _impair(self, servo: ServoEmulator, frame: bytes) -> bytes | None:
        f = servo.faults
        if f.drop_reply_probability > 0.0 and servo.rng.random() < f.drop_reply_probability:
            servo.counters["dropped"] += 1
            self.counters.dropped_replies += 1
            return None
        if f.corrupt_reply_probability > 0.0 and servo.rng.random() < f.corrupt_reply_probability:
            servo.counters["corrupted"] += 1
            self.counters.corrupted_replies += 1
            out = bytearray(frame)
            bit = int(servo.rng.integers(0, 8 * len(out)))
            out[bit >> 3] ^= 1 << (bit & 7)
            return bytes(out)
        return frame
