"""A sans-I/O MAVLink 2 codec for one link, built on pymavlink's generated dialect.

pymavlink does the framing, CRC and field decoding; this class adds what a runtime needs around it: a
parser that never raises, stream offsets, resynchronisation one byte past a damaged header (pymavlink drops
the whole claimed length, which can swallow good frames after a corrupted length byte), a bounded buffer,
per-source sequence-gap counts, a per-link outgoing sequence number, signing with an injected clock, and
field-named encode errors.
"""

from __future__ import annotations

from typing import Any

from protocols.errors import EncodeError
from protocols.mavlink.dialect import (
    CRC_LEN,
    HEADER_LEN_V1,
    HEADER_LEN_V2,
    IFLAG_SIGNED,
    SIGNATURE_LEN,
    STX_V2,
    message_class_by_id,
    x25crc,
)
from protocols.mavlink.encoding import check_text_fields, encode_error, has_text_fields
from protocols.mavlink.events import (
    MavlinkCounters,
    MavlinkEvent,
    Rejected,
    SignatureRejected,
    UnknownMessage,
)
from protocols.mavlink.signing import SigningPolicy, VerifyingLink
from protocols.stream import ChecksumMismatch, Located, Skipped, Truncated

CHUNK = 4096
"""Bytes handed to pymavlink at a time: keeps its buffer (and the cost of a resync) small."""

_BAD_DATA = "BAD_DATA"
_COMPACT_AT = 512
"""Consumed bytes left at the front of pymavlink's buffer before they are dropped (amortises the copy)."""


_MESSAGE_API = ("pack", "crc_extra", "msgname", "get_type")
_PLAIN_CLASSES: set[type] = set()
"""Message classes already seen to be encodable and without ``char[]`` fields: their per-frame checks would pass
again (they test class attributes), so :meth:`MavlinkCodec.encode` skips them."""


def _check_id(argument: str, value: int) -> None:
    if not isinstance(value, int) or not 0 <= value <= 255:
        raise EncodeError(argument, value, "must be an integer 0..255")


def frame_msgid(raw: bytes | bytearray) -> int:
    """Message id from a MAVLink 1 or 2 frame header (-1 if the header is incomplete)."""
    if raw[0] == STX_V2:
        return int.from_bytes(raw[7:10], "little") if len(raw) >= HEADER_LEN_V2 else -1
    return raw[5] if len(raw) >= HEADER_LEN_V1 else -1


def x25crc_of(header_and_payload: bytes, msgid: int) -> int:
    """MAVLink CRC of a frame's bytes after STX up to the CRC, with the message's CRC_EXTRA folded in."""
    cls = message_class_by_id(msgid)
    crc = x25crc(header_and_payload)
    crc.accumulate(bytes([int(cls.crc_extra) if cls is not None else 0]))
    return int(crc.crc)


def _crc_pair(raw: bytes) -> tuple[int, int]:
    """(expected, received) CRC of a frame whose checksum failed."""
    signed = raw[0] == STX_V2 and bool(raw[2] & IFLAG_SIGNED)
    end = len(raw) - (SIGNATURE_LEN if signed else 0)
    received = int.from_bytes(raw[end - CRC_LEN : end], "little")
    return x25crc_of(raw[1 : end - CRC_LEN], frame_msgid(raw)), received


class MavlinkCodec:
    """One MAVLink link: ``feed`` bytes in, typed pymavlink messages out; ``encode`` messages to bytes.

    Not thread-safe; one owner per link. ``feed`` never raises.
    """

    def __init__(self, src_system: int, src_component: int, *, signing: SigningPolicy | None = None) -> None:
        _check_id("src_system", src_system)
        _check_id("src_component", src_component)
        self._ids = (src_system, src_component)
        self._link = VerifyingLink(src_system, src_component, signing)
        self._signing = signing
        self._seq = 0
        self._consumed = 0
        self.counters = MavlinkCounters()

    @property
    def sequence(self) -> int:
        """Sequence number the next encoded frame will carry."""
        return self._seq

    @property
    def buffered(self) -> int:
        """Bytes held for an incomplete frame."""
        return int(self._link.buf_len())

    @property
    def signing_timestamp(self) -> int:
        return int(self._link.signing.timestamp)

    def admits(self, data: bytes | bytearray | memoryview) -> bool:
        """Whether ``data`` (one datagram) carries a frame signed with this link's key that its replay state
        would accept now; True for any data on a link without signing. Checked on a scratch copy of the replay
        state: nothing of this codec changes (a pinned link asks this before it lets a new sender in)."""
        if self._signing is None:
            return True
        probe = MavlinkCodec(*self._ids, signing=self._signing)
        probe._link.signing.stream_timestamps = dict(self._link.signing.stream_timestamps)
        probe._link.signing.timestamp = self._link.signing.timestamp
        return any(m.get_signed() for m in probe.feed(data))

    def feed(self, data: bytes | bytearray | memoryview) -> list[Any]:
        """Decode what ``data`` completes; return the accepted messages in stream order."""
        return self._run(data, None)

    def feed_events(self, data: bytes | bytearray | memoryview) -> list[MavlinkEvent]:
        """Like :meth:`feed`, but every frame and error as an event with its absolute stream offset."""
        events: list[MavlinkEvent] = []
        self._run(data, events)
        return events

    def flush(self) -> list[MavlinkEvent]:
        """End of stream: frames hidden behind a false start, then the trailing partial frame; resets the parser.

        The held bytes begin with a header whose frame never completed. If whole frames follow its first byte,
        the header was noise (reported as one skipped byte) and the rest is scanned again; otherwise the held
        bytes are one truncated frame.
        """
        events: list[MavlinkEvent] = []
        while True:
            raw, offset = self._take_pending()
            if not raw:
                return events
            saved = self.counters.as_dict()
            rescan: list[MavlinkEvent] = []
            self._consumed = offset + 1
            self._run(raw[1:], rescan)
            self._consumed = offset + len(raw)
            if any(isinstance(e, Located) for e in rescan):
                self.counters.bytes_skipped += 1
                events += [Skipped(offset, raw[:1]), *rescan]
                continue
            self._take_pending()
            for name, value in saved.items():
                setattr(self.counters, name, value)
            self.counters.truncated += 1
            events.append(Truncated(offset, raw))
            return events

    def _take_pending(self) -> tuple[bytes, int]:
        """The held bytes and their stream offset, removed from pymavlink's buffer."""
        link = self._link
        raw = bytes(link.buf[link.buf_index :])
        link.buf = bytearray()
        link.buf_index = 0
        link.expected_length = HEADER_LEN_V1 + CRC_LEN
        return raw, self._consumed - len(raw)

    def encode(self, msg: Any) -> bytes:
        """Pack a message as a MAVLink 2 frame (signed if configured) with this link's next sequence number."""
        # Duck-typed: a message generated into any pymavlink dialect module packs the same way.
        cls = type(msg)
        if cls not in _PLAIN_CLASSES:
            if not all(hasattr(msg, a) for a in _MESSAGE_API) or msg.id < 0:
                raise EncodeError("msg", msg, "not an encodable MAVLink message")
            check_text_fields(msg)
            if all(hasattr(cls, a) for a in _MESSAGE_API) and getattr(cls, "id", -1) >= 0 and not has_text_fields(cls):
                _PLAIN_CLASSES.add(cls)
        link = self._link
        link.seq = self._seq
        if self._signing is not None:
            link.sync_clock()
        try:
            frame = msg.pack(link)
        except Exception as exc:  # pymavlink raises struct.error, TypeError, IndexError...
            raise encode_error(msg, exc) from exc
        self._seq = (self._seq + 1) & 0xFF
        return bytes(frame)

    # -- scanning -------------------------------------------------------------------------------------------

    def _run(self, data: bytes | bytearray | memoryview, events: list[MavlinkEvent] | None) -> list[Any]:
        """The one scan loop behind feed and feed_events (kept flat: it is the decode hot path)."""
        link = self._link
        if self._signing is not None:
            link.sync_clock()
        step = link.next_message
        sources = self.counters.source_state
        out: list[Any] = []
        frames = lost = 0
        for start in range(0, len(data), CHUNK):
            piece = data if len(data) <= CHUNK else data[start : start + CHUNK]
            self._consumed += len(piece)
            link.buf.extend(piece)
            try:
                m = step()
            except Exception:
                m = self._recover()
            while m is not None:
                header = m._header
                if header.msgId >= 0:
                    key = header.srcSystem << 8 | header.srcComponent
                    state = sources.get(key)
                    if state is None:
                        sources[key] = [header.seq, 1, 0]
                    else:
                        gap = (header.seq - state[0] - 1) & 0xFF
                        state[0] = header.seq
                        state[1] += 1
                        if gap:
                            state[2] += gap
                            lost += gap
                    frames += 1
                    if events is None:
                        out.append(m)
                    else:
                        events.append(Located(self._offset_of(m), m, bytes(m._msgbuf)))
                else:
                    event = self._refuse(self._offset_of(m), m)
                    if events is not None:
                        events.append(event)
                if len(link.buf) == link.buf_index:
                    break  # all consumed: a step would only find nothing (a frame a chunk is the common case)
                try:
                    m = step()
                except Exception:
                    m = self._recover()
            if link.buf_index > _COMPACT_AT:  # drop consumed bytes (parse_char would, once the buffer runs dry)
                del link.buf[: link.buf_index]
                link.buf_index = 0
        self.counters.frames += frames
        self.counters.lost += lost
        return out

    def _offset_of(self, m: Any) -> int:
        return self._consumed - int(self._link.buf_len()) - len(m._msgbuf)

    def _recover(self) -> Any:
        """pymavlink raised (it must never take the link down): count it, skip a byte, go on."""
        link = self._link
        while True:
            self.counters.internal_errors += 1
            if link.buf_len() == 0:
                return None
            link.buf_index += 1
            link.expected_length = HEADER_LEN_V1 + CRC_LEN
            try:
                return link.parse_char(b"")
            except Exception:
                continue

    def _refuse(self, offset: int, m: Any) -> MavlinkEvent:
        raw = bytes(m._msgbuf)
        counters = self.counters
        if m.get_type() != _BAD_DATA:
            counters.unknown_msgid += 1
            self._rewind(raw)
            return UnknownMessage(offset, raw, frame_msgid(raw))
        reason = str(m.reason)
        if reason == "Bad prefix":
            counters.bytes_skipped += len(raw)
            return Skipped(offset, raw)
        if reason.startswith("invalid MAVLink CRC"):
            counters.checksum_errors += 1
            self._rewind(raw)
            expected, received = _crc_pair(raw)
            return ChecksumMismatch(offset, raw, expected, received)
        if reason == "Invalid signature":
            return self._signature_refused(offset, raw)
        counters.rejected += 1
        self._rewind(raw)
        return Rejected(offset, raw, reason)

    def _signature_refused(self, offset: int, raw: bytes) -> SignatureRejected:
        why = self._link.rejection or "bad_signature"
        self._link.rejection = None
        if why == "unsigned":
            self.counters.unsigned_refused += 1
        else:
            self.counters.signature_failures += 1
            self.counters.replays += why == "replay"
        return SignatureRejected(offset, raw, frame_msgid(raw), why)

    def _rewind(self, raw: bytes) -> None:
        """Resume scanning one byte after the start of a frame that failed its checks."""
        link = self._link
        if link.buf_len() == 0:
            link.buf = bytearray(raw[1:])
            link.buf_index = 0
        else:
            link.buf_index -= len(raw) - 1
        link.expected_length = HEADER_LEN_V1 + CRC_LEN


_EVENTS = (Skipped, ChecksumMismatch, Truncated, SignatureRejected, UnknownMessage, Rejected)
