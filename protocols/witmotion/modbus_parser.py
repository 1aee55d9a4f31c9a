"""Stream parser for Modbus-RTU traffic of the WitMotion RS485 models, following :mod:`protocols.stream`.

RTU frames carry no start byte (real masters split them by 3.5 characters of silence, which a byte stream does
not keep), so every offset is a candidate and the CRC decides. ``direction``:

* ``"host"`` — what the host sends: 8-byte read (0x03) and write (0x06) requests.
* ``"bus"`` — what the host receives: read responses (5 + N bytes, N from the byte count), write echoes
  (8 bytes) and exceptions (5 bytes). A request seen here is the adapter echoing the host's own bytes: it is
  decoded, counted in ``echoes`` and remembered, so the next read response knows its start register.
  :meth:`ModbusParser.expect` tells the parser about a request sent out of band.
* ``None`` — a sniffer on the wire: requests and responses interleaved.

A 0x03 frame is ambiguous on a shared wire (request 8 bytes, response 5 + N); the pending request of that
address decides which reading is tried first, and the CRC settles it. A 0x06 frame equal to the pending write of
its address is that write's echo. Resync after a CRC failure slides one byte. Accounting is that of
:class:`protocols.witmotion.WitParser`: frame bytes + ``bytes_skipped`` + truncated tail = bytes fed.
"""

from __future__ import annotations

from typing import Literal

from protocols.errors import DecodeError
from protocols.stream import ChecksumMismatch, Located, ParserCounters, Skipped, StreamEvent, Truncated
from protocols.witmotion.modbus import (
    EXCEPTION_FLAG,
    READ_HOLDING,
    WRITE_SINGLE,
    ModbusFrame,
    ModbusRequest,
    ReadRequest,
    WriteRequest,
    crc16_modbus,
    decode_request,
    decode_response,
)

Direction = Literal["host", "bus"] | None
ModbusEvent = StreamEvent[ModbusFrame]
_REQUEST, _RESPONSE = 0, 1


class ModbusParser:
    """Incremental Modbus-RTU decoder. ``feed`` never raises."""

    def __init__(self, direction: Direction = None) -> None:
        if direction not in ("host", "bus", None):
            raise ValueError(f"direction must be 'host', 'bus' or None, not {direction!r}")
        self.direction = direction
        self._buf = bytearray()
        self._base = 0
        self._pending: dict[int, ModbusRequest] = {}
        self.counters = ParserCounters()

    def expect(self, request: ModbusRequest) -> None:
        """Note a request sent by the host, so its response is matched (start register, echo)."""
        self._pending[request.address] = request

    def feed(self, data: bytes | bytearray | memoryview) -> list[ModbusFrame]:
        return [e.frame for e in self._scan(data, final=False) if isinstance(e, Located)]

    def feed_events(self, data: bytes | bytearray | memoryview) -> list[ModbusEvent]:
        return self._scan(data, final=False)

    def flush(self) -> list[ModbusEvent]:
        """End of stream: decide the held-back tail (frames still in it are found; the rest is Truncated)."""
        return self._scan(b"", final=True)

    def _candidates(self, buf: bytearray, j: int) -> list[tuple[int, int]] | None:
        """(kind, length) readings of a frame at ``j``; None when two bytes are not there yet."""
        if j + 2 > len(buf):
            return None
        address, fn = buf[j], buf[j + 1]
        if not 0x01 <= address <= 0xF7:
            return []
        if fn == WRITE_SINGLE:
            return [(_REQUEST if self.direction == "host" else _RESPONSE, 8)]
        if fn & EXCEPTION_FLAG and fn & 0x7F in (READ_HOLDING, WRITE_SINGLE):
            return [] if self.direction == "host" else [(_RESPONSE, 5)]
        if fn != READ_HOLDING:
            return []
        if self.direction == "host":
            return [(_REQUEST, 8)]
        out = [(_REQUEST, 8)]
        pending = self._pending.get(address)
        if j + 3 > len(buf):
            out.append((_RESPONSE, 256))  # byte count not seen yet: wait for it
        elif buf[j + 2] and buf[j + 2] % 2 == 0:
            # the answer to a pending read has exactly its count; any other count is tried last (the pending
            # request may be stale: its reply was lost and a new request of ours was damaged)
            expected = isinstance(pending, ReadRequest) and buf[j + 2] == 2 * pending.count
            response = (_RESPONSE, 5 + buf[j + 2])
            out = [response, *out] if expected else [*out, response]
        return out

    def _decode(self, frame: bytes, kind: int) -> ModbusFrame:
        address = frame[0]
        pending = self._pending.get(address)
        if kind == _REQUEST or (frame[1] == WRITE_SINGLE and self.direction is None and frame != _encoded(pending)):
            request = decode_request(frame)
            self._pending[address] = request
            if self.direction == "bus":
                self.counters.echoes += 1
            return request
        response = decode_response(frame, pending)
        self._pending.pop(address, None)
        return response

    def _scan(self, data: bytes | bytearray | memoryview, final: bool) -> list[ModbusEvent]:
        buf = self._buf
        buf += data
        n = len(buf)
        events: list[ModbusEvent] = []
        gap = i = 0
        truncated_at: int | None = None  # first offset of the current gap that waited for more bytes
        while i < n:
            cands = self._candidates(buf, i)
            if cands is None:
                if not final:
                    break
                cands = [(_RESPONSE, n + 1)]
            waiting = False
            found: tuple[int, int] | None = None
            mismatch: tuple[int, int, int] | None = None
            for kind, length in cands:
                if i + length > n:
                    waiting = True
                    continue
                received = buf[i + length - 2] | buf[i + length - 1] << 8
                expected = crc16_modbus(buf[i : i + length - 2])
                if expected == received:
                    found = (kind, length)
                    break
                mismatch = mismatch or (length, expected, received)
            if found is not None:
                kind, length = found
                raw = bytes(buf[i : i + length])
                try:
                    frame = self._decode(raw, kind)
                except DecodeError:  # a CRC-valid frame of a shape these IMUs never send
                    i += 1
                    continue
                self._close_gap(events, gap, i, None)
                events.append(Located(self._base + i, frame, raw))
                self.counters.frames += 1
                i = gap = i + length
                truncated_at = None
                continue
            if waiting and not final:
                break
            if waiting and truncated_at is None:
                truncated_at = i
            if mismatch is not None and not waiting:
                # everything before this event is resync garbage now, even a tail that had waited for more bytes:
                # a Truncated reported later must start after it, or events would go back in the stream
                self._close_gap(events, gap, i, None)
                gap = i
                truncated_at = None
                length, expected, received = mismatch
                self.counters.checksum_errors += 1
                events.append(ChecksumMismatch(self._base + i, bytes(buf[i : i + length]), expected, received))
            i += 1
        self._close_gap(events, gap, i, truncated_at if final else None)
        del buf[:i]
        self._base += i
        return events

    def _close_gap(self, events: list[ModbusEvent], start: int, stop: int, truncated_at: int | None) -> None:
        cut = stop if truncated_at is None else truncated_at
        if cut > start:
            self.counters.bytes_skipped += cut - start
            events.append(Skipped(self._base + start, bytes(self._buf[start:cut])))
        if stop > cut:
            self.counters.truncated += 1
            events.append(Truncated(self._base + cut, bytes(self._buf[cut:stop])))


def _encoded(request: ModbusRequest | None) -> bytes | None:
    return request.encode() if isinstance(request, WriteRequest) else None
