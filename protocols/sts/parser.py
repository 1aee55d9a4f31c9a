"""Stream parsers for the STS bus, following :mod:`protocols.stream`.

:class:`HostParser` finds instruction packets (host → bus), :class:`BusParser` status packets (bus → host),
:class:`RawParser` either kind as raw frames (for the dissector of mixed captures).

The hunt: ``bytes.find`` for ``FF FF``, then ID, LEN and the checksum (a frame's bytes from ID through CHK sum
to 0xFF mod 256). A candidate that fails (bad ID, impossible LEN or INST/ERR code, bad checksum, impossible
content) costs one byte: the scan resumes at the second ``FF``. Every byte fed ends up in exactly one of: a frame,
a ``Skipped`` run, a stripped echo, or the retained tail; ``ChecksumMismatch``/``Oversize``/``Truncated`` events
describe failed candidates whose bytes are then reported as skipped.

The checksum has a blind spot: LEN one too large, with the next frame's first ``FF`` taken as checksum, sums
right. The damaged frame then takes one byte of its successor, which is lost too; a driver that checks the
data length against its request rejects the damaged one.
"""

from __future__ import annotations

from collections import deque
from typing import Any, ClassVar, Generic, TypeVar, cast

from protocols.records import record_slots
from protocols.stream import ChecksumMismatch, Oversize, ParserCounters, Skipped, StreamEvent, Truncated, located
from protocols.sts.packets import (
    BROADCAST_ID,
    HEADER,
    INSTRUCTION_BY_CODE,
    MAX_ID,
    MAX_LEN,
    MAX_STATUS_LEN,
    SERVO_ERROR_BY_CODE,
    InstructionPacket,
    StatusPacket,
    checksum,
)

F = TypeVar("F")

# A frozen dataclass's __init__ sets each field through object.__setattr__, which costs more than the whole
# rest of the hunt per frame; the ID, code and body of a frame are valid once its checksum and code are. The
# packets are filled in _make itself rather than by a maker, whose call would be a measurable share of the hunt.
_blank_status, (_set_status_id, _set_status_error, _set_status_data) = record_slots(StatusPacket)
_blank_instruction, (_set_instruction_id, _set_instruction, _set_params) = record_slots(InstructionPacket)


class _Scanner(Generic[F]):
    """The frame hunt shared by the STS parsers; subclasses say which IDs, LENs and contents are possible."""

    _max_id: ClassVar[int]
    _max_len: ClassVar[int]
    _code_ok: ClassVar[bytes]
    """Per INST/ERR byte value, nonzero if a frame may carry it: checked before waiting for the body, so a false
    header with a long LEN and an impossible code does not hold the hunt for up to 254 bytes."""
    _long_len: ClassVar[int] = MAX_LEN
    """A candidate with a larger LEN that holds a whole valid frame is taken for a false header (see BusParser)."""

    def __init__(self) -> None:
        self._buf = b""
        self._base = 0
        self.counters = ParserCounters()

    def _make(self, buf: bytes, start: int, end: int) -> F | None:
        """The frame at ``buf[start:end]`` (checksum already good), or None if its content is impossible."""
        raise NotImplementedError

    def feed(self, data: bytes | bytearray | memoryview) -> list[F]:
        """Complete frames found so far, in stream order. Never raises."""
        return cast("list[F]", self._feed(bytes(data), False))  # a string: no generic alias built per call

    def feed_events(self, data: bytes | bytearray | memoryview) -> list[StreamEvent[F]]:
        """Every event with its absolute stream offset. Never raises."""
        return cast("list[StreamEvent[F]]", self._feed(bytes(data), True))

    def flush(self) -> list[StreamEvent[F]]:
        """End of stream: frames still hidden in the tail, and the partial frame as ``Truncated``."""
        out: list[Any] = []
        if self._buf:
            self._scan(self._buf, out, True, True)
        return out

    def _feed(self, data: bytes, events: bool) -> list[Any]:
        out: list[Any] = []
        if self._buf:
            self._scan(self._buf + data, out, events, False)
        elif not self._whole_frame(data, out, events):
            self._scan(data, out, events, False)
        return out

    def _whole_frame(self, data: bytes, out: list[Any], events: bool) -> bool:
        """The usual chunk, one reply a write: ``data`` is exactly one good frame (nothing retained). Takes it with
        the outcome :meth:`_scan` would have, without its hunt; False (nothing done) for anything else."""
        frame = self._take_whole(data)
        if frame is None:
            return False
        out.append(located(self._base - len(data), frame, data) if events else frame)
        return True

    def _take_whole(self, data: bytes) -> F | None:
        """:meth:`_whole_frame`'s check and bookkeeping: the frame (counted, its bytes consumed) or None."""
        n = len(data)
        length = n - 4
        if (
            length < 2
            or data[0] != 0xFF
            or data[1] != 0xFF
            or data[3] != length
            or data[2] > self._max_id
            or length > self._max_len
            or length > self._long_len
            or not self._code_ok[data[4]]
            or sum(data) & 0xFF != 0xFD  # ID..CHK sum to 0xFF mod 256; the header FF FF adds 0x1FE
        ):
            return None
        frame = self._make(data, 0, n)
        if frame is None:
            return None
        self.counters.frames += 1
        self._base += n
        return frame

    def _scan(self, buf: bytes, out: list[Any], events: bool, final: bool) -> None:
        """Hunt frames in ``buf`` (retained tail + new bytes, starting at stream offset ``self._base``)."""
        counters = self.counters
        base = self._base
        max_id = self._max_id
        max_len = self._max_len
        make = self._make
        code_ok = self._code_ok
        long_len = self._long_len
        find = buf.find
        n = len(buf)
        acc = scan = 0  # acc: first byte not yet accounted for; scan: where the hunt resumes
        truncated = False
        found = 0  # frames, added to the counters once at the end
        while True:
            h = find(HEADER, scan)
            if h < 0:
                keep = n - 1 if not final and scan < n and buf[n - 1] == 0xFF else n
                break
            if h + 4 > n:
                if not final:
                    keep = h
                    break
                if h + 2 < n and buf[h + 2] > max_id:
                    scan = h + 1
                    continue
                if not truncated:
                    truncated = True
                    counters.truncated += 1
                    if events:
                        acc = self._skip(buf, acc, h, out)
                        out.append(Truncated(base + h, buf[h:]))
                keep = n
                break
            if buf[h + 2] > max_id:
                scan = h + 1
                continue
            length = buf[h + 3]
            if length < 2 or length > max_len:
                counters.oversize += 1
                if events:
                    acc = self._skip(buf, acc, h, out)
                    out.append(Oversize(base + h, buf[h : h + 4], length))
                scan = h + 1
                continue
            if h + 4 < n and not code_ok[buf[h + 4]]:
                scan = h + 1
                continue
            end = h + 4 + length
            if length > long_len and self._holds_a_frame(buf, h + 2, min(end, n)):
                scan = h + 1
                continue
            if end > n:
                if not final:
                    keep = h
                    break
                if not truncated:
                    truncated = True
                    counters.truncated += 1
                    if events:
                        acc = self._skip(buf, acc, h, out)
                        out.append(Truncated(base + h, buf[h:]))
                scan = h + 1
                continue
            if sum(buf[h + 2 : end]) & 0xFF != 0xFF:
                counters.checksum_errors += 1
                if events:
                    acc = self._skip(buf, acc, h, out)
                    out.append(ChecksumMismatch(base + h, buf[h:end], checksum(buf[h + 2 : end - 1]), buf[end - 1]))
                scan = h + 1
                continue
            frame = make(buf, h, end)
            if frame is None:
                scan = h + 1
                continue
            if h > acc:
                counters.bytes_skipped += h - acc
                if events:
                    out.append(Skipped(base + acc, buf[acc:h]))
            found += 1
            out.append(located(base + h, frame, buf[h:end]) if events else frame)
            acc = scan = end
        if keep > acc:
            counters.bytes_skipped += keep - acc
            if events:
                out.append(Skipped(base + acc, buf[acc:keep]))
        counters.frames += found
        self._buf = buf[keep:]
        self._base = base + keep

    def _holds_a_frame(self, buf: bytes, lo: int, hi: int) -> bool:
        """Whether ``buf[lo:hi]`` contains a whole frame with a good checksum (the content left to ``_make``)."""
        j = buf.find(HEADER, lo, hi)
        while j >= 0:
            if j + 4 < hi and buf[j + 2] <= self._max_id and self._code_ok[buf[j + 4]]:
                length = buf[j + 3]
                end = j + 4 + length
                if 2 <= length <= self._max_len and end <= hi and sum(buf[j + 2 : end]) & 0xFF == 0xFF:
                    return True
            j = buf.find(HEADER, j + 1, hi)
        return False

    def _skip(self, buf: bytes, acc: int, upto: int, out: list[Any]) -> int:
        """Report ``buf[acc:upto]`` as skipped now, so events stay in offset order; returns the new ``acc``."""
        if upto > acc:
            self.counters.bytes_skipped += upto - acc
            out.append(Skipped(self._base + acc, buf[acc:upto]))
        return upto


class HostParser(_Scanner[InstructionPacket]):
    """Host → bus: instruction packets (IDs 0–254, LEN ≤ 255, known instruction codes only)."""

    _max_id = BROADCAST_ID
    _max_len = MAX_LEN
    _code_ok = bytes(code is not None for code in INSTRUCTION_BY_CODE)

    def _make(self, buf: bytes, start: int, end: int) -> InstructionPacket | None:
        instruction = INSTRUCTION_BY_CODE[buf[start + 4]]
        if instruction is None:
            return None
        packet = _blank_instruction()
        _set_instruction_id(packet, buf[start + 2])
        _set_instruction(packet, instruction)
        _set_params(packet, buf[start + 5 : end - 1])
        return packet


class BusParser(_Scanner[StatusPacket]):
    """Bus → host: status packets (IDs 0–253, LEN ≤ :data:`MAX_STATUS_LEN`, ERR bit 7 clear), with echo stripping.

    On a one-wire bus the host hears its own frames. Call :meth:`expect_echo` with the bytes just written: when
    they arrive next in the stream they are dropped and counted in ``counters.echoes`` (an echoed READ is also
    a valid status packet, so the checksum cannot tell). Bytes retained from before the write are finished as a
    stream of their own (a cut-off reply is ``Truncated``). If the next bytes differ, the expectation is dropped
    and they are parsed normally. Stripped echoes produce no event; offsets still count their bytes.
    """

    _max_id = MAX_ID
    _max_len = MAX_STATUS_LEN
    _code_ok = bytes(error <= 0x7F for error in range(256))
    # Replies of more than 128 data bytes are rare (the memory table has 87) but legal up to the SDK's limit. In
    # line noise a false header with such a LEN would swallow the real replies behind it (its checksum passes one
    # time in 256) and hold the hunt meanwhile; one that holds a whole valid reply gives way to that reply.
    _long_len = 130

    def __init__(self) -> None:
        super().__init__()
        self._echoes: deque[bytes] = deque()
        self._echo_matched = 0

    def expect_echo(self, data: bytes | bytearray | memoryview) -> None:
        """The host has just written ``data`` on the bus; expect to hear it back next."""
        if data:
            self._echoes.append(bytes(data))

    @property
    def pending_echoes(self) -> int:
        return len(self._echoes)

    def feed_whole(self, data: bytes) -> StatusPacket | None:
        """:meth:`feed_events` of the usual chunk, one reply exactly, with nothing retained or expected as echo: its
        packet, with the counters and offsets ``feed_events`` leaves (its one event would be ``Located`` at the
        chunk's offset). None, and nothing done, for any other chunk: feed that one to :meth:`feed_events`."""
        if self._buf or self._echoes or type(data) is not bytes:
            return None
        return self._take_whole(data)

    def _make(self, buf: bytes, start: int, end: int) -> StatusPacket | None:
        error = buf[start + 4]
        if error > 0x7F:
            return None
        packet = _blank_status()
        _set_status_id(packet, buf[start + 2])
        _set_status_error(packet, SERVO_ERROR_BY_CODE[error])
        _set_status_data(packet, buf[start + 5 : end - 1])
        return packet

    def _feed(self, data: bytes, events: bool) -> list[Any]:
        if not self._echoes:
            return super()._feed(data, events)
        out: list[Any] = []
        data = self._strip_echoes(data, out, events)
        if data:
            self._scan(self._buf + data if self._buf else data, out, events, False)
        return out

    def _strip_echoes(self, data: bytes, out: list[Any], events: bool) -> bytes:
        while self._echoes and data:
            echo = self._echoes[0]
            matched = self._echo_matched
            if self._buf and not matched:
                self._scan(self._buf, out, events, True)
            want = echo[matched:]
            if data.startswith(want):
                self.counters.echoes += 1
                self._base += len(echo)
                self._echo_matched = 0
                self._echoes.popleft()
                data = data[len(want) :]
            elif want.startswith(data):
                self._echo_matched = matched + len(data)
                data = b""
            else:
                self._echoes.popleft()
                self._echo_matched = 0
                data = echo[:matched] + data
        return data

    def flush(self) -> list[StreamEvent[StatusPacket]]:
        if self._echo_matched:
            self._buf += self._echoes[0][: self._echo_matched]
            self._echo_matched = 0
        self._echoes.clear()
        return super().flush()


class RawParser(_Scanner[bytes]):
    """Either direction: checksum-valid frames as raw bytes, for mixed one-wire captures.

    A frame is refused only if it can be neither an instruction nor a status packet."""

    _max_id = BROADCAST_ID
    _max_len = MAX_LEN
    _code_ok = bytes(code <= 0x7F or INSTRUCTION_BY_CODE[code] is not None for code in range(256))

    def _make(self, buf: bytes, start: int, end: int) -> bytes | None:
        code = buf[start + 4]
        if INSTRUCTION_BY_CODE[code] is None and (code > 0x7F or buf[start + 2] > MAX_ID):
            return None
        return buf[start:end]
