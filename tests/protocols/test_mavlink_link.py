"""MAVLink link health: signing (against pymavlink's signer and verifier), sequence gaps, the MavlinkDissector."""

from __future__ import annotations

import io
import json

import pytest
from mavlink_helpers import KEY, T0, reference_link, sent_bytes
from pymavlink.dialects.v20 import common

from protocols.errors import EncodeError
from protocols.mavlink import (
    MavlinkCodec,
    MavlinkDissector,
    SignatureRejected,
    SigningPolicy,
    dialect,
    signing_timestamp,
    x25crc_of,
)
from protocols.stream import Located


class Clock:
    """An injected signing clock the test moves by hand."""

    def __init__(self, now: int = T0) -> None:
        self.now = now

    def __call__(self) -> int:
        return self.now


def _signed_codec(clock: Clock, link_id: int = 0, **kw: object) -> MavlinkCodec:
    return MavlinkCodec(1, 191, signing=SigningPolicy(KEY, link_id, clock, **kw))  # type: ignore[arg-type]


def _heartbeat() -> object:
    return dialect.MAVLink_heartbeat_message(2, 12, 0x81, 0, 4, 3)


def _pymavlink_signed(n: int, stamp: int = T0, src: tuple[int, int] = (1, 1)) -> list[bytes]:
    mav, out = reference_link(src=src)
    mav.signing.secret_key = KEY
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 3
    mav.signing.timestamp = stamp
    frames = []
    for _ in range(n):
        start = out.tell()
        mav.send(mav.heartbeat_encode(2, 3, 0, 0, 4, 3))
        frames.append(out.getvalue()[start:])
    return frames


def test_signing_timestamp_epoch() -> None:
    assert signing_timestamp(1_420_070_400.0) == 0
    assert signing_timestamp(1_420_070_401.5) == 150_000


def test_pymavlink_signed_frames_are_accepted() -> None:
    rx = _signed_codec(Clock())
    got = [m for f in _pymavlink_signed(5) for m in rx.feed(f)]
    assert len(got) == 5 and all(m.get_signed() and m.get_link_id() == 3 for m in got)
    assert rx.counters.signature_failures == 0


def test_our_signed_frames_verify_in_pymavlink() -> None:
    clock = Clock()
    tx = _signed_codec(clock, link_id=7)
    ref = common.MAVLink(None, 0, 0)
    ref.signing.secret_key = KEY
    ref.signing.allow_unsigned_callback = lambda _mav, _id: False  # refuse anything not properly signed
    for i in range(4):
        clock.now = T0 + 1000 * i
        frame = tx.encode(_heartbeat())
        assert len(frame) == 21 + 13 and frame[2] & 1
        assert int.from_bytes(frame[-12:-6], "little") == T0 + 1000 * i  # timestamp from the injected clock
        msg = ref.parse_buffer(frame)[0]
        assert msg.get_signed() and msg.get_link_id() == 7
    assert ref.signing.goodsig_count == 4 and ref.signing.badsig_count == 0


def test_outgoing_timestamp_never_goes_backwards() -> None:
    clock = Clock()
    tx = _signed_codec(clock)
    first = tx.encode(_heartbeat())
    clock.now -= 10_000_000  # the wall clock is stepped back
    second = tx.encode(_heartbeat())
    stamp = [int.from_bytes(f[-12:-6], "little") for f in (first, second)]
    assert stamp[1] > stamp[0]


def _retag(frame: bytes, pos: int, xor: int) -> bytes:
    """Change one byte and re-seal the CRC: only the signature can catch it."""
    bad = bytearray(frame)
    bad[pos] ^= xor
    end = len(bad) - 13
    crc = x25crc_of(bytes(bad[1 : end - 2]), msgid=0)
    bad[end - 2 : end] = crc.to_bytes(2, "little")
    return bytes(bad)


def test_tampered_frames_are_refused_and_counted() -> None:
    frames = _pymavlink_signed(3)
    rx = _signed_codec(Clock())
    payload_tampered = _retag(frames[0], 12, 0x04)
    sig_tampered = frames[1][:-1] + bytes([frames[1][-1] ^ 1])
    events = rx.feed_events(payload_tampered + sig_tampered + frames[2])
    rejected = [e for e in events if isinstance(e, SignatureRejected)]
    assert [e.reason for e in rejected] == ["bad_signature", "bad_signature"]
    assert [e.offset for e in rejected] == [0, len(frames[0])]
    assert [type(e) for e in events] == [SignatureRejected, SignatureRejected, Located]
    assert rx.counters.signature_failures == 2 and rx.counters.frames == 1


def test_replay_is_refused() -> None:
    frames = _pymavlink_signed(2)
    rx = _signed_codec(Clock())
    assert len(rx.feed(frames[0] + frames[1])) == 2
    assert rx.feed(frames[0]) == [] and rx.feed(frames[1]) == []
    assert rx.counters.replays == 2 and rx.counters.signature_failures == 2


def test_forged_future_timestamp_does_not_lock_out_the_stream() -> None:
    genuine = _pymavlink_signed(2)
    forged = _retag(_pymavlink_signed(1, stamp=T0 + 10**9)[0], 12, 0x02)
    rx = _signed_codec(Clock())
    assert rx.feed(forged) == []
    assert len(rx.feed(genuine[0] + genuine[1])) == 2


def test_stale_new_stream_is_refused() -> None:
    old = _pymavlink_signed(1, stamp=T0 - 7_000_000)  # 70 s behind our clock
    rx = _signed_codec(Clock())
    events = rx.feed_events(old[0])
    assert isinstance(events[0], SignatureRejected) and events[0].reason == "stale_stream"


def test_unsigned_refused_when_required_except_whitelist() -> None:
    unsigned, _ = sent_bytes()
    mav, out = reference_link()
    mav.send(mav.radio_status_encode(200, 190, 80, 30, 25, 0, 0))
    rx = _signed_codec(Clock(), allow_unsigned=frozenset({"RADIO_STATUS"}))
    got = rx.feed(unsigned + out.getvalue())
    assert [m.get_type() for m in got] == ["RADIO_STATUS"]
    assert rx.counters.unsigned_refused == 10 and rx.counters.signature_failures == 0


def test_unsigned_allowed_when_not_required_but_bad_signatures_still_refused() -> None:
    unsigned, _ = sent_bytes()
    rx = _signed_codec(Clock(), require_signed=False)
    assert len(rx.feed(unsigned)) == 10
    bad = _retag(_pymavlink_signed(1)[0], 12, 0x01)
    assert rx.feed(bad) == [] and rx.counters.signature_failures == 1


def test_signing_config_is_validated() -> None:
    with pytest.raises(EncodeError, match="secret_key"):
        SigningPolicy(b"short", 0, Clock())
    with pytest.raises(EncodeError, match="link_id"):
        SigningPolicy(KEY, 256, Clock())
    with pytest.raises(EncodeError):
        SigningPolicy(KEY, 0, Clock(), allow_unsigned=frozenset({"NOT_A_MESSAGE"}))


def _sequence(codec: MavlinkCodec, src: tuple[int, int], seqs: list[int]) -> bytes:
    mav, out = reference_link(src=src)
    for s in seqs:
        mav.seq = s
        mav.send(mav.heartbeat_encode(2, 3, 0, 0, 4, 3))
    return out.getvalue()


def test_sequence_gaps_counted_per_source() -> None:
    rx = MavlinkCodec(255, 190)
    a = _sequence(rx, (1, 1), [250, 251, 254, 255, 0, 1, 5])
    b = _sequence(rx, (1, 191), [0, 1, 2, 3])
    rx.feed(a[:63] + b + a[63:])
    assert rx.counters.lost_by_source() == {(1, 1): 2 + 3, (1, 191): 0}
    assert rx.counters.lost == 5 and rx.counters.frames == 11
    assert rx.counters.sources()["1:1"] == {"frames": 7, "lost": 5, "last_seq": 5}


def test_dissector_records_are_json_with_offsets_and_errors() -> None:
    stream, _ = sent_bytes()
    bad = bytearray(stream[:21])
    bad[14] ^= 0x40
    data = b"\x00\x00" + bytes(bad) + stream + stream[:10]
    dis = MavlinkDissector()
    records = dis.feed(data[:50]) + dis.feed(data[50:]) + dis.flush()
    lines = [json.loads(json.dumps(r, allow_nan=False)) for r in records]
    kinds = [r["type"] for r in lines]
    assert kinds[:2] == ["skipped", "checksum_error"] and kinds[-1] == "truncated"
    frames = [r for r in lines if r["type"] not in {"skipped", "checksum_error", "truncated"}]
    assert [r["type"] for r in frames][:3] == ["HEARTBEAT", "ATTITUDE_QUATERNION", "SCALED_IMU"]
    assert frames[0]["offset"] == 2 + 21 and frames[0]["sysid"] == 1 and frames[0]["seq"] == 0
    assert frames[0]["code"] == 0 and frames[0]["length"] == 21 and frames[0]["direction"] is None
    assert frames[0]["enums"]["type"] == "MAV_TYPE_QUADROTOR"
    assert bytes.fromhex(frames[0]["bytes"]) == stream[:21]
    odometry = next(r for r in frames if r["type"] == "ODOMETRY")
    assert odometry["fields"]["pose_covariance"][0] == "nan" and odometry["units"]["x"] == "m"
    assert lines[-1]["offset"] == len(data) - 10 and dis.counters.truncated == 1
    imu = next(r for r in frames if r["type"] == "SCALED_IMU")
    assert imu["fields"]["zacc"] == -1003 and imu["units"]["zacc"] == "mG"
    assert imu["si"]["zacc"] == [pytest.approx(-1003 * 9.80665e-3), "m/s/s"]
    assert imu["si"]["temperature"] == [pytest.approx(37.12), "degC"]


def test_dissector_shows_signature_facts() -> None:
    frame = _pymavlink_signed(1)[0]
    record = MavlinkDissector().feed(frame)[0]
    assert record["signed"] is True and record["link_id"] == 3 and record["signature_timestamp"] == T0


def test_mavlink1_frames_from_old_radios_still_decode() -> None:
    from pymavlink.dialects.v10 import common as v1

    out = io.BytesIO()
    mav = v1.MAVLink(out, 51, 68)
    mav.send(mav.radio_status_encode(200, 190, 80, 30, 25, 0, 0))
    assert out.getvalue()[0] == 0xFE
    got = MavlinkCodec(255, 190).feed(out.getvalue() + sent_bytes()[0])
    assert got[0].get_type() == "RADIO_STATUS" and (got[0].get_srcSystem(), got[0].get_srcComponent()) == (51, 68)
    assert got[0].rssi == 200 and len(got) == 11


def test_dissector_with_key_verifies() -> None:
    frame = _pymavlink_signed(1)[0]
    record = MavlinkDissector(signing=SigningPolicy(KEY, 0, Clock())).feed(frame)[0]
    assert record["signature_verified"] is True
    tampered = MavlinkDissector(signing=SigningPolicy(KEY, 0, Clock())).feed(frame[:-1] + b"\x00")[0]
    assert tampered["type"] == "signature_rejected" and tampered["error"] == "bad_signature"
