"""STS stream parsers: framing, splits, garbage, corruption, truncation, echo stripping."""

from __future__ import annotations

import itertools
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.errors import EncodeError
from protocols.stream import ChecksumMismatch, Located, Oversize, Skipped, Truncated
from protocols.sts import (
    MAX_STATUS_DATA,
    MAX_STATUS_LEN,
    BusParser,
    HostParser,
    Instruction,
    InstructionPacket,
    RawParser,
    ServoError,
    StatusPacket,
    decode_status,
    encode_status,
    ping,
    read,
    sync_read,
    sync_write,
    write,
)

Parser = HostParser | BusParser | RawParser

REPLY_1 = bytes.fromhex("FF FF 01 0A 00 00 08 00 00 00 00 79 1E 55")
REPLY_2 = bytes.fromhex("FF FF 02 0A 00 FF 07 00 00 00 00 77 23 53")
ACK = bytes.fromhex("FF FF 03 02 00 FA")
STATUS_FRAMES = [REPLY_1, REPLY_2, ACK, encode_status(StatusPacket(4, ServoError.OVERLOAD, b"\xff\xff\x00"))]
HOST_FRAMES = [
    write(1, 42, b"\x00\x08"),
    sync_read(56, 8, [1, 2]),
    ping(1),
    read(1, 56, 2),
    sync_write(46, 2, {1: b"\xff\xff"}),
]

garbage = st.binary(max_size=12).map(lambda b: b.replace(b"\xff", b"\x00"))
statuses = st.builds(StatusPacket, st.integers(0, 253), st.integers(0, 0x7F).map(ServoError), st.binary(max_size=20))

# Deterministic examples, no deadline: the suite runs on a loaded 2-core machine.
FIXED = settings(deadline=None, derandomize=True, database=None, max_examples=200)


def _feed_all(parser: Parser, chunks: list[bytes]) -> list[Any]:
    frames: list[Any] = []
    for chunk in chunks:
        frames += parser.feed(chunk)
    return frames


def _events(parser: Parser, chunks: list[bytes]) -> list[Any]:
    events: list[Any] = []
    for chunk in chunks:
        events += parser.feed_events(chunk)
    return events + parser.flush()


def _check_accounting(parser: Parser, events: list[Any], total: int, echo_bytes: int = 0) -> None:
    """Frames + skipped runs + echoes cover every byte exactly once, and the events agree with the counters."""
    located = [e for e in events if isinstance(e, Located)]
    skipped = [e for e in events if isinstance(e, Skipped)]
    covered = sum(len(e.raw) for e in located) + sum(len(e.raw) for e in skipped) + echo_bytes
    assert covered == total
    assert parser.counters.bytes_skipped == sum(len(e.raw) for e in skipped)
    assert parser.counters.frames == len(located)
    assert parser.counters.checksum_errors == sum(isinstance(e, ChecksumMismatch) for e in events)
    assert parser.counters.oversize == sum(isinstance(e, Oversize) for e in events)
    assert parser.counters.truncated == sum(isinstance(e, Truncated) for e in events)
    offsets = [e.offset for e in events]
    assert offsets == sorted(offsets)
    spans = sorted((e.offset, e.offset + len(e.raw)) for e in located + skipped)
    for (_, end), (start, _) in itertools.pairwise(spans):
        assert end <= start


@pytest.mark.parametrize(("factory", "frames"), [(BusParser, STATUS_FRAMES), (HostParser, HOST_FRAMES)])
def test_whole_split_everywhere_and_bytewise(factory: type[Parser], frames: list[bytes]) -> None:
    stream = b"".join(frames)
    expected = factory().feed(stream)
    assert len(expected) == len(frames)
    for cut in range(len(stream) + 1):
        parser = factory()
        assert _feed_all(parser, [stream[:cut], stream[cut:]]) == expected, cut
        assert parser.counters.frames == len(frames) and parser.counters.bytes_skipped == 0
    parser = factory()
    assert _feed_all(parser, [stream[i : i + 1] for i in range(len(stream))]) == expected
    events = _events(factory(), [stream])
    starts = [sum(map(len, frames[:k])) for k in range(len(frames))]
    assert [e.offset for e in events] == starts
    assert [e.raw for e in events] == frames


@FIXED
@given(st.lists(st.tuples(garbage, statuses), min_size=1, max_size=8), garbage, st.data())
def test_garbage_before_between_and_after(
    pieces: list[tuple[bytes, StatusPacket]], tail: bytes, data: st.DataObject
) -> None:
    stream = b"".join(g + encode_status(p) for g, p in pieces) + tail
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=6)))
    chunks = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
    parser = BusParser()
    events = _events(parser, chunks)
    assert [e.frame for e in events if isinstance(e, Located)] == [p for _, p in pieces]
    assert parser.counters.bytes_skipped == sum(len(g) for g, _ in pieces) + len(tail)
    _check_accounting(parser, events, len(stream))


def test_ff_noise_is_resynchronised() -> None:
    for noise in (b"\xff", b"\xff\xff", b"\xff\xff\xff", b"\xff\xff\x01\x00", b"\xff\xff\x01\xf0\x00", b"\xff\xff\xfe"):
        stream = noise + REPLY_1 + noise + REPLY_2 + noise
        for chunks in ([stream], [stream[i : i + 1] for i in range(len(stream))]):
            parser = BusParser()
            events = _events(parser, chunks)
            assert [e.raw for e in events if isinstance(e, Located)] == [REPLY_1, REPLY_2], noise
            _check_accounting(parser, events, len(stream))


def test_impossible_lengths_count_as_oversize() -> None:
    for length in (0, 1, MAX_STATUS_LEN + 1, 255):
        parser = BusParser()
        events = _events(parser, [b"\xff\xff\x01" + bytes((length,)) + REPLY_1])
        assert parser.counters.oversize == 1 and [e.raw for e in events if isinstance(e, Located)] == [REPLY_1]
        assert next(e for e in events if isinstance(e, Oversize)).length == length
    big = write(1, 0, bytes(252))
    assert big[3] == 255
    assert HostParser().feed(big) == [InstructionPacket(1, Instruction.WRITE, bytes(253))]
    assert BusParser().feed(encode_status(StatusPacket(1, ServoError.NONE, bytes(128))))[0].data == bytes(128)


def test_long_read_replies_up_to_the_sdk_limit_decode() -> None:
    """Feetech's SDK reads replies with LEN up to 250: a READ of 130 bytes (or the whole table) must decode."""
    for n in (71, 129, 130, MAX_STATUS_DATA):
        data = bytes((7 * k) & 0xFF for k in range(n))
        reply = encode_status(StatusPacket(3, ServoError.NONE, data))
        assert reply[3] == n + 2
        stream = b"\x00\xff" + reply + REPLY_1
        for chunks in ([stream], [stream[i : i + 5] for i in range(0, len(stream), 5)]):
            parser = BusParser()
            events = _events(parser, chunks)
            assert [e.frame for e in events if isinstance(e, Located)] == [
                StatusPacket(3, ServoError.NONE, data),
                decode_status(REPLY_1),
            ]
            _check_accounting(parser, events, len(stream))
    assert read(1, 0, MAX_STATUS_DATA)[6] == MAX_STATUS_DATA
    with pytest.raises(EncodeError):
        read(1, 0, MAX_STATUS_DATA + 1)
    with pytest.raises(EncodeError):
        encode_status(StatusPacket(1, ServoError.NONE, bytes(MAX_STATUS_DATA + 1)))


def test_every_flipped_bit_loses_only_its_frame() -> None:
    frames = [REPLY_1, REPLY_2, ACK]
    stream = b"".join(frames)
    for k, frame in enumerate(frames):
        start = stream.index(frame)
        for i in range(start, start + len(frame)):
            for bit in range(8):
                damaged = bytearray(stream)
                damaged[i] ^= 1 << bit
                parser = BusParser()
                events = _events(parser, [bytes(damaged)])
                found = [e.raw for e in events if isinstance(e, Located)]
                others = [f for j, f in enumerate(frames) if j != k]
                if any(e.offset == start for e in events if isinstance(e, Located)):
                    # The checksum's blind spot: LEN + 1 with the next frame's first FF as "checksum" sums
                    # right, so the damaged frame swallows one byte of its successor. Only that one is lost too.
                    assert i == start + 3 and damaged[i] == frame[3] + 1 and k + 1 < len(frames)
                    del others[k]
                assert [f for f in found if f in others] == others, (k, i, bit)
                assert frame not in found
                assert parser.counters.checksum_errors + parser.counters.oversize + parser.counters.bytes_skipped > 0
                _check_accounting(parser, events, len(damaged))


def test_bad_checksum_reports_mismatch_then_next_frame() -> None:
    bad = bytearray(REPLY_1)
    bad[-1] ^= 0x01
    parser = BusParser()
    events = _events(parser, [bytes(bad) + REPLY_2])
    mismatch = next(e for e in events if isinstance(e, ChecksumMismatch))
    assert (mismatch.offset, mismatch.raw, mismatch.expected, mismatch.received) == (0, bytes(bad), 0x55, 0x54)
    assert [e.raw for e in events if isinstance(e, Located)] == [REPLY_2]
    assert parser.counters.checksum_errors == 1 and parser.counters.bytes_skipped == len(REPLY_1)


def test_truncation_at_every_cut() -> None:
    frames = [REPLY_1, ACK, REPLY_2]
    stream = b"".join(frames)
    bounds = [0]
    for f in frames:
        bounds.append(bounds[-1] + len(f))
    for cut in range(len(stream) + 1):
        parser = BusParser()
        events = _events(parser, [stream[:cut]])
        whole = [f for f, end in zip(frames, bounds[1:], strict=True) if end <= cut]
        assert [e.raw for e in events if isinstance(e, Located)] == whole
        start = max(b for b in bounds if b <= cut)
        inside = cut - start  # bytes of the cut frame that arrived
        assert parser.counters.truncated == (1 if inside >= 2 else 0), cut
        if inside >= 2:
            assert next(e for e in events if isinstance(e, Truncated)) == Truncated(start, stream[start:cut])
        _check_accounting(parser, events, cut)


def test_flush_finds_a_frame_inside_a_false_header() -> None:
    stream = b"\xff\xff\x01\x40\x00" + ACK
    parser = BusParser()
    assert parser.feed(stream) == []
    events = parser.flush()
    assert [e.raw for e in events if isinstance(e, Located)] == [ACK]
    assert parser.counters.truncated == 1
    assert parser.flush() == []


def test_a_false_header_with_a_long_len_gives_way_to_the_replies_it_holds() -> None:
    """LEN 200 is a legal reply now; a false one must neither hold nor swallow the whole replies behind it."""
    replies = [REPLY_1, REPLY_2, ACK]
    for tail in (b"", bytes(300)):  # still waiting for its 204 bytes / long enough to be checked (and fail)
        stream = b"\xff\xff\x01\xc8\x00" + b"".join(replies) + tail
        parser = BusParser()
        events = parser.feed_events(stream)
        assert [e.raw for e in events if isinstance(e, Located)] == replies
        _check_accounting(parser, events, len(stream))
    # a genuine long reply whose data holds no whole frame is still one frame, even fed byte by byte
    data = bytes(range(200))
    reply = encode_status(StatusPacket(1, ServoError.NONE, data))
    parser = BusParser()
    assert [f.data for i in range(len(reply)) for f in parser.feed(reply[i : i + 1])] == [data]


def test_a_false_header_with_an_impossible_code_does_not_hold_the_hunt() -> None:
    """ERR with bit 7 set (status) or an unknown instruction code: the frame behind is found without waiting."""
    for parser, frame, code in ((BusParser(), ACK, 0x80), (HostParser(), ping(2), 0x07), (RawParser(), ACK, 0x90)):
        stream = b"\xff\xff\x01\xf0" + bytes((code,)) + frame
        events = parser.feed_events(stream)
        assert [e.raw for e in events if isinstance(e, Located)] == [frame], parser
        _check_accounting(parser, events, len(stream))


def test_host_parser_skips_non_instructions() -> None:
    parser = HostParser()
    assert parser.feed(ACK + ping(2)) == [InstructionPacket(2, Instruction.PING, b"")]
    assert parser.counters.bytes_skipped == len(ACK)


def test_raw_parser_takes_both_directions() -> None:
    parser = RawParser()
    assert parser.feed(ping(1) + REPLY_1 + sync_read(56, 8, [1, 2])) == [ping(1), REPLY_1, sync_read(56, 8, [1, 2])]


@FIXED
@given(st.binary(max_size=300), st.sampled_from([HostParser, BusParser, RawParser]), st.data())
def test_feed_never_raises_and_accounts_every_byte(stream: bytes, factory: type[Parser], data: st.DataObject) -> None:
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=5)))
    chunks = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
    fast = factory()
    slow = factory()
    frames = _feed_all(fast, chunks)
    events = _events(slow, chunks)
    assert frames == [e.frame for e in events if isinstance(e, Located)][: len(frames)]
    tail = fast.flush()
    assert frames + [e.frame for e in tail if isinstance(e, Located)] == [
        e.frame for e in events if isinstance(e, Located)
    ]
    assert fast.counters == slow.counters
    _check_accounting(slow, events, len(stream))


# -- echo stripping --------------------------------------------------------------------------------------------


def test_echo_of_read_is_stripped() -> None:
    request = read(1, 56, 2)
    reply = encode_status(StatusPacket(1, ServoError.NONE, b"\x00\x08"))
    parser = BusParser()
    parser.expect_echo(request)
    events = _events(parser, [request + reply])
    assert [e.frame for e in events if isinstance(e, Located)] == [StatusPacket(1, ServoError.NONE, b"\x00\x08")]
    assert events[0].offset == len(request)
    assert parser.counters.echoes == 1 and parser.counters.bytes_skipped == 0
    _check_accounting(parser, events, len(request + reply), echo_bytes=len(request))


def test_echo_split_at_every_byte() -> None:
    first = sync_write(46, 2, {1: b"\x00\x00", 2: b"\x10\x00"})
    request = first + sync_read(56, 8, [1, 2])
    stream = request + REPLY_1 + REPLY_2
    for cut in range(len(stream) + 1):
        parser = BusParser()
        parser.expect_echo(first)
        parser.expect_echo(request[len(first) :])
        frames = _feed_all(parser, [stream[:cut], stream[cut:]])
        assert [f.servo_id for f in frames] == [1, 2], cut
        assert parser.counters.echoes == 2 and parser.pending_echoes == 0
    parser = BusParser()
    parser.expect_echo(request)
    assert [f.servo_id for f in _feed_all(parser, [bytes((b,)) for b in stream])] == [1, 2]


def test_echo_that_never_arrives() -> None:
    parser = BusParser()
    parser.expect_echo(read(1, 56, 8))
    assert [f.servo_id for f in parser.feed(REPLY_1)] == [1]
    assert parser.counters.echoes == 0 and parser.pending_echoes == 0


def test_echo_mismatch_after_partial_match_parses_normally() -> None:
    parser = BusParser()
    parser.expect_echo(read(3, 56, 2))  # FF FF 03 04 ...
    frames = _feed_all(parser, [ACK[:3], ACK[3:]])  # FF FF 03 | 02 00 FA
    assert frames == [StatusPacket(3, ServoError.NONE, b"")]
    assert parser.counters.echoes == 0 and parser.counters.frames == 1


def test_partial_echo_at_end_of_stream_is_parsed() -> None:
    parser = BusParser()
    parser.expect_echo(ACK + b"\x00")
    assert parser.feed(ACK) == []
    events = parser.flush()
    assert [e.raw for e in events if isinstance(e, Located)] == [ACK]
    assert parser.counters.echoes == 0


def test_reply_cut_off_by_the_host_write_is_truncated() -> None:
    request = read(2, 56, 8)
    parser = BusParser()
    events = parser.feed_events(REPLY_1[:7])
    parser.expect_echo(request)
    events += parser.feed_events(request + REPLY_2)
    assert [e.raw for e in events if isinstance(e, Located)] == [REPLY_2]
    assert events[0] == Truncated(0, REPLY_1[:7])
    assert parser.counters.truncated == 1 and parser.counters.echoes == 1
    _check_accounting(parser, events + parser.flush(), 7 + len(request) + len(REPLY_2), echo_bytes=len(request))


def test_without_expect_echo_a_read_echo_fools_the_parser() -> None:
    request = read(1, 56, 2)
    frames = BusParser().feed(request + REPLY_1)
    assert frames[0] == StatusPacket(1, ServoError.ANGLE, b"\x38\x02")


host_frames = st.one_of(
    st.builds(read, st.integers(0, 253), st.integers(0, 255), st.integers(1, MAX_STATUS_DATA)),
    st.builds(ping, st.integers(0, 254)),
    st.builds(write, st.integers(0, 254), st.integers(0, 255), st.binary(min_size=1, max_size=16)),
    st.builds(lambda ids: sync_read(56, 6, ids), st.lists(st.integers(0, 253), min_size=1, max_size=6, unique=True)),
)


@FIXED
@given(st.lists(st.tuples(host_frames, st.lists(statuses, max_size=3)), min_size=1, max_size=5), st.data())
def test_echoes_and_replies_in_any_chunking(
    cycles: list[tuple[bytes, list[StatusPacket]]], data: st.DataObject
) -> None:
    """A driver's view: expect_echo before each write, then feed what arrives in arbitrary pieces."""
    parser = BusParser()
    found: list[StatusPacket] = []
    for request, replies in cycles:
        parser.expect_echo(request)
        stream = request + b"".join(encode_status(r) for r in replies)
        cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=4)))
        chunks = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
        found += _feed_all(parser, chunks)
    assert found == [r for _, replies in cycles for r in replies]
    assert parser.counters.echoes == len(cycles) and parser.counters.bytes_skipped == 0


@FIXED
@given(
    st.lists(
        st.one_of(statuses.map(encode_status), st.binary(max_size=16), st.sampled_from(HOST_FRAMES)),
        min_size=1,
        max_size=8,
    ),
    st.lists(st.booleans(), min_size=8, max_size=8),
)
def test_feed_whole_takes_exactly_what_feed_events_would(chunks: list[bytes], echo: list[bool]) -> None:
    """Either one packet with the state feed_events leaves (its only event Located at the chunk's offset), or None
    and nothing done; so a driver may try it first on every chunk."""
    fast, slow = BusParser(), BusParser()
    taken = 0
    for chunk, expect in zip(chunks, echo, strict=False):
        if expect:  # an echo pending makes every chunk go the full way
            fast.expect_echo(HOST_FRAMES[0])
            slow.expect_echo(HOST_FRAMES[0])
        before = (fast.counters.frames, fast._base, fast._buf, fast.pending_echoes)
        packet = fast.feed_whole(chunk)
        events = slow.feed_events(chunk)
        if packet is None:
            assert (fast.counters.frames, fast._base, fast._buf, fast.pending_echoes) == before
            assert fast.feed_events(chunk) == events
        else:
            taken += 1
            assert [type(e) for e in events] == [Located] and events[0].frame == packet
            assert events[0].offset == fast._base - len(chunk) and events[0].raw == chunk
        assert fast.counters == slow.counters and fast._base == slow._base and fast._buf == slow._buf
    assert fast.flush() == slow.flush()


def test_feed_whole_takes_a_lone_reply_and_nothing_else() -> None:
    parser = BusParser()
    assert parser.feed_whole(REPLY_1) == decode_status(REPLY_1)
    assert parser.feed_whole(REPLY_1 + REPLY_2) is None  # two frames: the hunt's business
    assert parser.feed_whole(REPLY_1[:5]) is None and parser.counters.frames == 1
    parser.expect_echo(read(1, 56, 8))
    assert parser.feed_whole(REPLY_2) is None  # an echo is expected first
