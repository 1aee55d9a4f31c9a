"""MavlinkCodec against pymavlink as the independent reference: decode, encode, framing robustness."""

from __future__ import annotations

import random
from itertools import pairwise

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mavlink_helpers import ardupilot_bytes, fields_of, flight_messages, reference_link, sent_bytes
from pymavlink.dialects.v20 import common

from protocols.errors import EncodeError
from protocols.mavlink import (
    MAX_FRAME_LEN,
    MavlinkCodec,
    build_message,
    dialect,
    frame_size,
    link_load,
    min_frame_size,
    wire_time_s,
)
from protocols.stream import ChecksumMismatch, Located, Skipped, Truncated


def _frames(data: bytes) -> list[bytes]:
    """Split pymavlink's own output into frames with pymavlink's own parser."""
    ref = common.MAVLink(None, 0, 0)
    return [bytes(m.get_msgbuf()) for m in ref.parse_buffer(data) or []]


STREAM, SENT = sent_bytes()
FRAMES = _frames(STREAM)
REF = common.MAVLink(None, 0, 0).parse_buffer(STREAM)


def test_reference_frames_decode_identically() -> None:
    codec = MavlinkCodec(255, 190)
    got = codec.feed(STREAM)
    assert [m.get_type() for m in got] == [m.get_type() for m in SENT]
    for ours, ref in zip(got, REF, strict=True):
        assert fields_of(ours) == fields_of(ref)
        assert (ours.get_srcSystem(), ours.get_srcComponent(), ours.get_crc()) == (1, 1, ref.get_crc())
    assert [m.get_seq() for m in got] == list(range(len(SENT)))
    assert codec.counters.frames == len(SENT)
    assert codec.counters.lost == 0 and codec.counters.checksum_errors == 0


def test_ardupilot_and_px4_messages_share_one_codec() -> None:
    codec = MavlinkCodec(255, 190)
    got = codec.feed(ardupilot_bytes() + STREAM)
    assert [m.get_type() for m in got[:2]] == ["AHRS2", "MEMINFO"]
    assert got[0].lat == 473977420 and got[1].freemem32 == 123456
    assert len(got) == 2 + len(SENT)


def test_our_encoding_decodes_in_pymavlink() -> None:
    codec = MavlinkCodec(1, 191)
    mav, sent = reference_link(src=(1, 191))
    ref = common.MAVLink(None, 0, 0)
    for i in range(300):
        msg = flight_messages(mav)[i % 10]
        frame = codec.encode(msg)
        mav.send(msg)
        assert frame == sent.getvalue()[-len(frame) :]  # byte-identical to pymavlink's own send()
        decoded = ref.parse_buffer(frame)
        assert decoded is not None and len(decoded) == 1
        assert decoded[0].get_type() == msg.get_type()
        assert (decoded[0].get_seq(), decoded[0].get_srcSystem(), decoded[0].get_srcComponent()) == (i % 256, 1, 191)
        assert frame[0] == 0xFD  # MAVLink 2 regardless of environment
    assert codec.sequence == 300 % 256


def test_failed_encode_names_the_field_and_keeps_the_sequence() -> None:
    codec = MavlinkCodec(1, 191)
    with pytest.raises(EncodeError) as info:
        codec.encode(dialect.MAVLink_heartbeat_message(300, 12, 0, 0, 4, 3))
    assert info.value.argument == "HEARTBEAT.type" and info.value.value == 300
    with pytest.raises(EncodeError) as info:
        codec.encode(build_message("COMMAND_LONG", target_system=1, target_component=1, command=400,
                                   confirmation=0, param1="arm", param2=0, param3=0, param4=0, param5=0,
                                   param6=0, param7=0))
    assert info.value.argument == "COMMAND_LONG.param1"
    with pytest.raises(EncodeError, match="param_id"):
        codec.encode(build_message("PARAM_SET", target_system=1, target_component=1, param_id="X" * 17,
                                   param_value=1.0, param_type=9))
    with pytest.raises(EncodeError, match="repr_offset_q"):
        codec.encode(build_message("ATTITUDE_QUATERNION", time_boot_ms=0, q1=1, q2=0, q3=0, q4=0, rollspeed=0,
                                   pitchspeed=0, yawspeed=0, repr_offset_q=[1.0, 0.0]))
    with pytest.raises(EncodeError):
        codec.encode(b"not a message")
    with pytest.raises(EncodeError, match="no such field"):
        build_message("HEARTBEAT", typ=2)
    with pytest.raises(EncodeError):
        MavlinkCodec(256, 1)
    assert codec.sequence == 0
    frame = codec.encode(build_message("PARAM_SET", target_system=1, target_component=1, param_id="MPC_XY_VEL_MAX",
                                       param_value=12.0, param_type=9))
    assert common.MAVLink(None, 0, 0).parse_buffer(frame)[0].param_id == "MPC_XY_VEL_MAX"


PROTOCOLS_MD_SIZES = {  # the design notes' PROTOCOLS.md §3: unsigned MAVLink 2 frame sizes
    "HEARTBEAT": 21, "SET_ATTITUDE_TARGET": 51, "SET_POSITION_TARGET_LOCAL_NED": 65, "HIGHRES_IMU": 75,
    "SCALED_IMU": 36, "RAW_IMU": 41, "ATTITUDE_QUATERNION": 60, "LOCAL_POSITION_NED": 40, "ODOMETRY": 245,
    "COMMAND_LONG": 45, "TIMESYNC": 28,
}


@pytest.mark.parametrize("name", sorted(PROTOCOLS_MD_SIZES))
def test_frame_size_matches_documented_figures(name: str) -> None:
    assert frame_size(name, signed=False) == PROTOCOLS_MD_SIZES[name]
    assert frame_size(name, signed=True) == PROTOCOLS_MD_SIZES[name] + 13


def test_link_load_matches_documented_budget() -> None:
    # PROTOCOLS.md §3: at 921600 baud HIGHRES_IMU at 1 kHz takes 81 %, SCALED_IMU or RAW_IMU 39-44 %
    assert link_load({"HIGHRES_IMU": 1000}, 921_600) == pytest.approx(0.81, abs=0.005)
    assert link_load({"SCALED_IMU": 1000}, 921_600) == pytest.approx(0.39, abs=0.005)
    assert link_load({"RAW_IMU": 1000}, 921_600) == pytest.approx(0.445, abs=0.005)
    both = link_load({"SCALED_IMU": 1000, "SET_ATTITUDE_TARGET": 100}, 921_600, signed=True)
    assert both == pytest.approx((49 * 1000 + 64 * 100) * 10 / 921_600)
    with pytest.raises(EncodeError):
        link_load({"HEARTBEAT": -1}, 921_600)
    with pytest.raises(EncodeError):
        wire_time_s("HEARTBEAT", 0)


def test_frame_size_bounds_every_encoded_frame() -> None:
    codec = MavlinkCodec(1, 1)
    mav, _ = reference_link()
    for msg in flight_messages(mav):
        frame = codec.encode(msg)
        assert min_frame_size() <= len(frame) <= frame_size(msg.get_type())
    heartbeat = codec.encode(dialect.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    assert len(heartbeat) == frame_size("HEARTBEAT")  # last byte (mavlink_version 3) is non-zero: full size
    with pytest.raises(EncodeError):
        frame_size("NOT_A_MESSAGE", signed=False)


def test_every_split_point_gives_the_same_messages_and_offsets() -> None:
    starts = [sum(len(f) for f in FRAMES[:i]) for i in range(len(FRAMES))]
    for cut in range(1, len(STREAM)):
        codec = MavlinkCodec(0, 0)
        events = codec.feed_events(STREAM[:cut]) + codec.feed_events(STREAM[cut:])
        assert [e.offset for e in events] == starts
        assert all(isinstance(e, Located) for e in events)
    codec = MavlinkCodec(0, 0)
    byte_by_byte = [m for i in range(len(STREAM)) for m in codec.feed(STREAM[i : i + 1])]
    assert [fields_of(m) for m in byte_by_byte] == [fields_of(m) for m in REF]


def test_garbage_between_frames_is_skipped_and_counted() -> None:
    rng = random.Random(7)
    data = bytearray()
    starts = []
    garbage_total = 0
    for frame in FRAMES * 5:
        junk = bytes(rng.choice([0x00, 0x55, 0xAA, 0x13]) for _ in range(rng.randrange(0, 9)))
        garbage_total += len(junk)
        data += junk
        starts.append(len(data))
        data += frame
    codec = MavlinkCodec(0, 0)
    events = codec.feed_events(bytes(data))
    assert [e.offset for e in events if isinstance(e, Located)] == starts
    assert sum(len(e.raw) for e in events if isinstance(e, Skipped)) == garbage_total
    assert codec.counters.bytes_skipped == garbage_total and codec.counters.frames == len(starts)


def test_false_start_with_huge_length_does_not_swallow_good_frames() -> None:
    # A noise byte 0xFD followed by length 0xFF: pymavlink alone would drop the next 267 bytes with it.
    noise = bytes([0xFD, 0xFF, 0x00, 0x00, 0x07, 0x01, 0x01, 0x21, 0x00, 0x00])
    data = noise + STREAM * 3
    bare = common.MAVLink(None, 0, 0)
    bare.robust_parsing = True
    bare_good = [m for m in bare.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
    codec = MavlinkCodec(0, 0)
    ours = codec.feed(data)
    assert len(ours) == 3 * len(SENT) > len(bare_good)
    assert codec.counters.checksum_errors == 1


def test_every_corrupted_byte_is_caught_and_the_next_frame_survives() -> None:
    target, follower = FRAMES[3], FRAMES[4]
    for pos in range(len(target)):
        for flip in (0x01, 0x80, 0xFF):
            bad = bytearray(target)
            bad[pos] ^= flip
            codec = MavlinkCodec(0, 0)
            out = codec.feed(bytes(bad) + follower + FRAMES[5] * 20)
            types = [m.get_type() for m in out]
            assert types[0] == "ODOMETRY", (pos, flip)  # the follower is never lost
            assert "HIGHRES_IMU" not in types, (pos, flip)  # the damaged frame is never accepted
            errors = codec.counters
            assert errors.checksum_errors + errors.bytes_skipped + errors.unknown_msgid + errors.rejected > 0


def test_truncated_frame_is_held_then_reported_on_flush() -> None:
    codec = MavlinkCodec(0, 0)
    assert codec.feed(STREAM[:-1]) and codec.buffered == len(FRAMES[-1]) - 1
    events = codec.flush()
    assert len(events) == 1 and isinstance(events[0], Truncated)
    assert events[0].offset == len(STREAM) - len(FRAMES[-1]) and events[0].raw == FRAMES[-1][:-1]
    assert codec.counters.truncated == 1 and codec.buffered == 0 and codec.flush() == []
    assert [m.get_type() for m in codec.feed(FRAMES[0])] == ["HEARTBEAT"]  # usable after flush


def test_checksum_event_carries_expected_and_received_crc() -> None:
    bad = bytearray(FRAMES[0])
    bad[12] ^= 0x10
    codec = MavlinkCodec(0, 0)
    events = codec.feed_events(bytes(bad))
    mismatch = [e for e in events if isinstance(e, ChecksumMismatch)]
    assert len(mismatch) == 1 and mismatch[0].offset == 0
    assert mismatch[0].received == int.from_bytes(FRAMES[0][-2:], "little")
    assert mismatch[0].expected != mismatch[0].received


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600), st.lists(st.integers(1, 64), max_size=12))
def test_feed_never_raises_and_buffer_stays_bounded(noise: bytes, cuts: list[int]) -> None:
    codec = MavlinkCodec(0, 0)
    data = noise + STREAM + noise[::-1]
    pos = 0
    for cut in [*cuts, len(data)]:
        codec.feed_events(data[pos : pos + cut])
        pos += cut
        assert codec.buffered <= MAX_FRAME_LEN
    codec.flush()
    assert codec.counters.frames >= 0 and codec.buffered == 0


def test_buffer_bounded_under_long_random_stream() -> None:
    rng = random.Random(3)
    codec = MavlinkCodec(0, 0)
    for _ in range(300):
        codec.feed(rng.randbytes(rng.randrange(1, 700)))
        assert codec.buffered <= MAX_FRAME_LEN
    assert codec.counters.internal_errors == 0


def test_flush_finds_frames_hidden_behind_a_false_start() -> None:
    noise = bytes([0xFD, 0xFF, 0x00, 0x00, 0x07, 0x01, 0x01, 0x21, 0x00, 0x00])
    codec = MavlinkCodec(0, 0)
    assert codec.feed(noise + FRAMES[0] + FRAMES[1] + FRAMES[2][:-3]) == []  # still waiting for 267 bytes
    events = codec.flush()
    assert [type(e) for e in events] == [Skipped, Skipped, Located, Located, Truncated]
    assert [e.offset for e in events[2:]] == [len(noise), len(noise) + len(FRAMES[0]),
                                              len(noise) + len(FRAMES[0]) + len(FRAMES[1])]
    assert events[-1].raw == FRAMES[2][:-3]
    assert codec.counters.frames == 2 and codec.counters.truncated == 1 and codec.buffered == 0
    assert codec.counters.bytes_skipped == len(noise)


def test_public_parse_char_fallback_decodes_the_same() -> None:
    rng = random.Random(5)
    data = b"".join(rng.randbytes(rng.randrange(0, 30)) + f for f in FRAMES * 20)
    fast, public = MavlinkCodec(0, 0), MavlinkCodec(0, 0)
    link = public._link
    link.next_message = lambda: link.parse_char(b"")  # what a pymavlink without the private step would use
    cuts = [0, *sorted(rng.sample(range(len(data)), 40)), len(data)]
    events = [(fast.feed_events(data[a:b]), public.feed_events(data[a:b])) for a, b in pairwise(cuts)]
    def facts(i: int) -> list[tuple[type, int, bytes]]:  # messages compare NaN fields unequal: compare bytes
        return [(type(e), e.offset, e.raw) for pair in events for e in pair[i]]

    assert facts(0) == facts(1)
    assert fast.counters.as_dict() == public.counters.as_dict() and fast.counters.frames == 20 * len(FRAMES)
