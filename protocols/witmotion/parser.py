"""Stream parser for the WitMotion IMU → host direction, following :mod:`protocols.stream`.

Framing: ``0x55``, a type byte, 8 data bytes, an 8-bit sum. A candidate is rejected, and the scan slides ONE byte
past its ``0x55`` (as the official SDK's ``WitSerialDataIn`` does), when its type is outside 0x50–0x5F or its
checksum fails. Reserved types 0x5B–0x5E with a good checksum are accepted as :class:`UnknownFrame`: the SDK
itself accepts any type whose checksum holds, and dropping a well-formed frame would only make the scan re-hunt
inside its payload.

Accounting: every byte fed is either part of a decoded frame, counted in ``bytes_skipped`` (garbage and the
``0x55`` of each rejected candidate), or reported by :meth:`flush` as ``Truncated``. ``Skipped`` events partition
exactly the skipped bytes; a ``ChecksumMismatch`` event shows the 11 bytes of the rejected candidate.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from protocols.stream import ChecksumMismatch, Located, ParserCounters, Skipped, StreamEvent, Truncated
from protocols.witmotion.frames import FRAME_CLASSES, FRAME_SIZE, RESERVED_TYPES, UnknownFrame, WitFrame

WitEvent = StreamEvent[WitFrame]
_Decoder = tuple[Callable[[Any, int], tuple[int, ...]], Callable[[Any], WitFrame]]


def _unknown(kind: int) -> Callable[[Any], WitFrame]:
    def make(raw: Any) -> WitFrame:
        return UnknownFrame(kind, raw)

    return make


def _decoder_table() -> list[_Decoder | None]:
    table: list[_Decoder | None] = [None] * 256
    for kind, cls in FRAME_CLASSES.items():
        table[kind] = (cls.LAYOUT.unpack_from, cls)
    for reserved in RESERVED_TYPES:
        table[reserved] = (UnknownFrame.LAYOUT.unpack_from, _unknown(reserved))
    return table


DECODERS = _decoder_table()


class WitParser:
    """Incremental decoder of the IMU's output stream. ``feed`` never raises."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._base = 0  # absolute stream offset of self._buf[0]
        self.counters = ParserCounters()

    def feed(self, data: bytes | bytearray | memoryview) -> list[WitFrame]:
        """Append ``data``; return the complete frames found, in stream order."""
        buf = self._buf
        buf += data
        n = len(buf)
        out: list[WitFrame] = []
        append = out.append
        find = buf.find
        table = DECODERS
        skipped = 0
        bad_sum = 0
        i = 0
        while True:
            if i < n and buf[i] == 0x55:  # frames are back to back in a healthy stream: skip the search
                j = i
            else:
                j = find(b"U", i)
                if j < 0:
                    skipped += n - i
                    i = n
                    break
                skipped += j - i
            end = j + FRAME_SIZE
            if end > n:
                if j + 1 < n and table[buf[j + 1]] is None:
                    skipped += 1
                    i = j + 1
                    continue
                i = j
                break
            entry = table[buf[j + 1]]
            if entry is None:
                skipped += 1
                i = j + 1
                continue
            if sum(buf[j : j + 10]) & 0xFF != buf[j + 10]:
                bad_sum += 1
                skipped += 1
                i = j + 1
                continue
            append(entry[1](entry[0](buf, j + 2)))
            i = end
        del buf[:i]
        self._base += i
        c = self.counters
        c.frames += len(out)
        c.bytes_skipped += skipped
        c.checksum_errors += bad_sum
        return out

    def feed_events(self, data: bytes | bytearray | memoryview) -> list[WitEvent]:
        """Like :meth:`feed` but returns every event with its absolute stream offset."""
        buf = self._buf
        buf += data
        n = len(buf)
        base = self._base
        events: list[WitEvent] = []
        c = self.counters
        gap = 0  # start of the current run of skipped bytes
        i = 0
        while True:
            j = buf.find(b"U", i)
            if j < 0:
                i = n
                break
            entry = DECODERS[buf[j + 1]] if j + 1 < n else None
            if j + 1 < n and entry is None:
                i = j + 1
                continue
            end = j + FRAME_SIZE
            if entry is None or end > n:
                i = j
                break
            received = buf[j + 10]
            expected = sum(buf[j : j + 10]) & 0xFF
            self._close_gap(events, base, gap, j)
            if expected != received:
                c.checksum_errors += 1
                events.append(ChecksumMismatch(base + j, bytes(buf[j:end]), expected, received))
                gap, i = j, j + 1  # the header byte opens the next skipped run
                continue
            c.frames += 1
            events.append(Located(base + j, entry[1](entry[0](buf, j + 2)), bytes(buf[j:end])))
            i = gap = end
        self._close_gap(events, base, gap, i)
        del buf[:i]
        self._base += i
        return events

    def _close_gap(self, events: list[WitEvent], base: int, start: int, stop: int) -> None:
        if stop > start:
            self.counters.bytes_skipped += stop - start
            events.append(Skipped(base + start, bytes(self._buf[start:stop])))

    def flush(self) -> list[WitEvent]:
        """End of stream: report a trailing partial frame as ``Truncated`` and reset."""
        if not self._buf:
            return []
        event = Truncated(self._base, bytes(self._buf))
        self.counters.truncated += 1
        self._base += len(self._buf)
        self._buf.clear()
        return [event]

    @property
    def buffered(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._buf)
