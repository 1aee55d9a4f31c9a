"""WitParser against the stream contract: splits, garbage, corruption, truncation, counters, events."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.stream import ChecksumMismatch, Located, Skipped, Truncated
from protocols.witmotion import (
    UnknownFrame,
    WitFrame,
    WitParser,
    acceleration_frame,
    angle_frame,
    angular_rate_frame,
    decode_frame,
    encode_frame,
    quaternion_frame,
)

VECTORS = [
    bytes.fromhex(h)
    for h in (
        "55 51 00 04 00 FE 00 08 C4 09 7D",
        "55 52 66 06 CD FC 01 00 C4 09 AA",
        "55 53 00 40 00 E0 FF 7F EB 46 77",
        "55 59 00 40 00 C0 00 20 00 E0 AE",
        "55 59 9C 7F 6F 03 AF FE 32 09 23",
    )
]
FRAMES = [decode_frame(v) for v in VECTORS]
STREAM = b"".join(VECTORS)


def random_frames(rng: random.Random, count: int) -> list[WitFrame]:
    makers = [
        lambda: acceleration_frame((rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2))),
        lambda: angular_rate_frame((rng.uniform(-500, 500), rng.uniform(-500, 500), rng.uniform(-50, 50))),
        lambda: angle_frame((rng.uniform(-180, 180), rng.uniform(-90, 90), rng.uniform(-180, 180))),
        lambda: quaternion_frame((rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0, rng.uniform(-1, 1))),
    ]
    return [makers[rng.randrange(4)]() for _ in range(count)]


def feed_chunks(data: bytes, cuts: list[int]) -> tuple[list[WitFrame], WitParser]:
    parser = WitParser()
    out: list[WitFrame] = []
    last = 0
    for cut in [*sorted(cuts), len(data)]:
        out += parser.feed(data[last:cut])
        last = cut
    return out, parser


def test_whole_stream() -> None:
    frames, parser = feed_chunks(STREAM, [])
    assert frames == FRAMES
    assert parser.counters.as_dict() == {
        "frames": 5,
        "checksum_errors": 0,
        "bytes_skipped": 0,
        "oversize": 0,
        "truncated": 0,
        "echoes": 0,
    }
    assert parser.buffered == 0


@pytest.mark.parametrize("cut", range(1, len(STREAM)))
def test_split_at_every_byte(cut: int) -> None:
    frames, parser = feed_chunks(STREAM, [cut])
    assert frames == FRAMES
    assert parser.counters.bytes_skipped == 0


def test_byte_by_byte() -> None:
    frames, parser = feed_chunks(STREAM, list(range(1, len(STREAM))))
    assert frames == FRAMES and parser.flush() == []


@pytest.mark.parametrize("where", ["before", "between", "after"])
def test_garbage_around_frames(where: str) -> None:
    garbage = b"\x00\x55\x13\x55\xff\x55\x55\x51\x01"  # false headers, valid types, bad sums
    parts = list(VECTORS)
    if where == "before":
        data = garbage + STREAM
    elif where == "between":
        data = b"".join(p + garbage for p in parts)
    else:
        data = STREAM + garbage
    for cuts in ([], list(range(1, len(data)))):
        frames, parser = feed_chunks(data, cuts)
        tail = parser.flush()
        assert frames == FRAMES
        trunc = sum(len(e.raw) for e in tail if isinstance(e, Truncated))
        assert 11 * len(frames) + parser.counters.bytes_skipped + trunc == len(data)


def test_resync_slides_one_byte_into_a_false_header() -> None:
    # a stray 0x55 right before a real frame: a parser dropping 11 bytes would lose the real frame
    frames, parser = feed_chunks(b"\x55" + VECTORS[0] + VECTORS[1], [])
    assert frames == FRAMES[:2]
    assert parser.counters.checksum_errors == 1 and parser.counters.bytes_skipped == 1


@pytest.mark.parametrize("bit", range(8 * 11))
def test_every_flipped_bit_loses_only_that_frame(bit: int) -> None:
    bad = bytearray(VECTORS[2])
    bad[bit // 8] ^= 1 << (bit % 8)
    data = VECTORS[0] + VECTORS[1] + bytes(bad) + VECTORS[3] + VECTORS[4]
    frames, _ = feed_chunks(data, [])
    assert frames[:2] == FRAMES[:2] and frames[-2:] == FRAMES[3:]
    assert FRAMES[2] not in frames
    assert len(frames) == 4


def test_truncated_frame_then_next_good_frame() -> None:
    data = VECTORS[0][:7] + VECTORS[1]
    frames, parser = feed_chunks(data, [3])
    assert frames == [FRAMES[1]]
    assert parser.counters.bytes_skipped == 7


def test_flush_reports_partial_frame() -> None:
    parser = WitParser()
    assert parser.feed(VECTORS[0] + VECTORS[1][:6]) == [FRAMES[0]]
    assert parser.flush() == [Truncated(11, VECTORS[1][:6])]
    assert parser.counters.truncated == 1 and parser.buffered == 0
    assert parser.flush() == []


def test_tail_with_impossible_type_is_not_held() -> None:
    parser = WitParser()
    parser.feed(b"\x55\x00\x01")
    assert parser.buffered == 0 and parser.counters.bytes_skipped == 3


def test_reserved_type_with_good_sum_is_a_frame_and_bad_type_is_not() -> None:
    body = b"\x55\x5d" + bytes(range(8))
    reserved = body + bytes((sum(body) & 0xFF,))
    body = b"\x55\x60" + bytes(range(8))
    bad_type = body + bytes((sum(body) & 0xFF,))
    frames, parser = feed_chunks(reserved + bad_type + VECTORS[0], [])
    assert isinstance(frames[0], UnknownFrame) and frames[0].frame_type == 0x5D
    assert frames[1:] == [FRAMES[0]]
    assert parser.counters.bytes_skipped == 11


def test_feed_never_raises_on_random_bytes() -> None:
    rng = random.Random(3)
    parser = WitParser()
    total = 0
    for _ in range(200):
        chunk = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 64)))
        total += len(chunk)
        parser.feed(chunk)
    trunc = sum(len(e.raw) for e in parser.flush() if isinstance(e, Truncated))
    assert 11 * parser.counters.frames + parser.counters.bytes_skipped + trunc == total


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32), st.lists(st.integers(0, 400), max_size=12))
def test_feed_and_feed_events_agree_on_noisy_streams(seed: int, cuts: list[int]) -> None:
    rng = random.Random(seed)
    frames = random_frames(rng, 30)
    data = bytearray()
    for f in frames:
        wire = bytearray(encode_frame(f))
        if rng.random() < 0.1:
            wire[rng.randrange(11)] ^= 1 << rng.randrange(8)
        data += wire
        if rng.random() < 0.2:
            data += bytes(rng.choice((0x55, rng.randrange(256))) for _ in range(rng.randrange(1, 5)))
    data_b = bytes(data)
    got_fast, fast = feed_chunks(data_b, [c for c in cuts if c < len(data_b)])
    fast_tail = fast.flush()

    slow = WitParser()
    events = []
    last = 0
    for cut in [*sorted(c for c in cuts if c < len(data_b)), len(data_b)]:
        events += slow.feed_events(data_b[last:cut])
        last = cut
    events += slow.flush()
    assert [e.frame for e in events if isinstance(e, Located)] == got_fast
    assert slow.counters == fast.counters
    assert [e for e in events if isinstance(e, Truncated)] == fast_tail
    # events are in stream order, carry the bytes at their offsets, and skipped runs are the skipped bytes
    offsets = [e.offset for e in events]
    assert offsets == sorted(offsets)
    for e in events:
        assert data_b[e.offset : e.offset + len(e.raw)] == e.raw
    assert sum(len(e.raw) for e in events if isinstance(e, Skipped)) == slow.counters.bytes_skipped
    assert sum(1 for e in events if isinstance(e, ChecksumMismatch)) == slow.counters.checksum_errors


def test_events_of_a_corrupted_stream() -> None:
    bad = bytearray(VECTORS[0])
    bad[10] ^= 0x01
    parser = WitParser()
    events = parser.feed_events(b"ab" + bytes(bad) + VECTORS[1])
    assert events[0] == Skipped(0, b"ab")
    assert events[1] == ChecksumMismatch(2, bytes(bad), 0x7D, 0x7C)
    assert isinstance(events[-1], Located) and events[-1].offset == 13 and events[-1].frame == FRAMES[1]
    assert sum(len(e.raw) for e in events if isinstance(e, Skipped)) == 2 + 11


def test_long_noisy_stream_finds_every_intact_frame() -> None:
    rng = random.Random(11)
    frames = random_frames(rng, 2000)
    data = bytearray()
    intact = []
    for f in frames:
        wire = bytearray(encode_frame(f))
        if rng.random() < 0.02:
            wire[rng.randrange(2, 11)] ^= 0x10
        else:
            intact.append(f)
        data += wire
        if rng.random() < 0.05:
            data += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 8)))
    got, _ = feed_chunks(bytes(data), list(range(0, len(data), 37)))
    # every intact frame is found, in order; noise may add a rare false frame (1/256 chance per false header)
    it = iter(got)
    assert all(any(f == g for g in it) for f in intact)
    assert len(got) - len(intact) <= len(frames) // 100


@st.composite
def _frames_and_cuts(draw: st.DrawFn) -> tuple[list[WitFrame], bytes, list[int]]:
    from protocols.witmotion import FRAME_CLASSES

    int16 = st.integers(-32768, 32767)
    frames: list[WitFrame] = []
    for kind in draw(st.lists(st.sampled_from(sorted(FRAME_CLASSES)), min_size=1, max_size=12)):
        cls = FRAME_CLASSES[kind]
        sizes = {
            "h": int16,
            "H": st.integers(0, 65535),
            "B": st.integers(0, 255),
            "i": st.integers(-(2**31), 2**31 - 1),
        }
        raw = tuple(draw(sizes[c]) for c in cls.LAYOUT.format.lstrip("<"))
        frames.append(cls(raw))  # type: ignore[arg-type]
    data = b"".join(encode_frame(f) for f in frames)
    cuts = draw(st.lists(st.integers(0, len(data)), max_size=10))
    return frames, data, cuts


@settings(max_examples=150, deadline=None)
@given(_frames_and_cuts())
def test_every_kind_survives_any_chunking(case: tuple[list[WitFrame], bytes, list[int]]) -> None:
    frames, data, cuts = case
    got, parser = feed_chunks(data, cuts)
    assert got == frames
    assert parser.flush() == [] and parser.counters.bytes_skipped == 0
