"""The capture dissector (``aet-decode``'s STS decoder), the capture file and the wire-time arithmetic."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from types import ModuleType

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.errors import EncodeError
from protocols.sts import (
    ServoError,
    StatusPacket,
    StsDissector,
    encode_status,
    offset_cal,
    ping,
    read,
    sync_read,
    sync_write_registers,
    write,
    write_register,
)
from protocols.sts.wire import (
    BITS_PER_BYTE,
    instruction_size,
    return_delay_s,
    status_size,
    sync_cycle_time_s,
    sync_read_reply_size,
    sync_read_request_size,
    sync_write_size,
    wire_time_s,
)

ROOT = Path(__file__).resolve().parents[2]
STEP = 2 * math.pi / 4096
REPLY_1 = bytes.fromhex("FF FF 01 0A 00 00 08 00 00 00 00 79 1E 55")
REPLY_2 = bytes.fromhex("FF FF 02 0A 00 FF 07 00 00 00 00 77 23 53")


def _decode(stream: bytes, direction: str | None = None, chunk: int | None = None) -> tuple[list[dict], StsDissector]:
    dissector = StsDissector(direction)  # type: ignore[arg-type]
    step = chunk or max(1, len(stream))
    records = [r for i in range(0, len(stream), step) for r in dissector.feed(stream[i : i + step])]
    records += dissector.flush()
    json.dumps(records)  # JSON-ready
    return records, dissector


def test_sync_read_replies_are_named_with_units() -> None:
    stream = sync_read(56, 8, [1, 2]) + REPLY_1 + REPLY_2
    for chunk in (None, 1, 5):
        records, dissector = _decode(stream, chunk=chunk)
        assert [r["type"] for r in records] == ["SYNC_READ", "STATUS", "STATUS"]
        request, first, second = records
        fields = request["fields"]
        assert fields["ids"] == [1, 2] and fields["address"] == 56 and fields["length"] == 8
        assert "present_temperature" in request["fields"]["registers"]
        for record, steps, volts, celsius in ((first, 2048, 12.1, 30), (second, 2047, 11.9, 35)):
            regs = record["fields"]["registers"]
            assert record["fields"]["request"] == "SYNC_READ" and record["direction"] == "bus"
            assert regs["present_position"]["raw"] == steps
            assert regs["present_position"]["value"] == pytest.approx(steps * STEP)
            assert regs["present_position"]["unit"] == "rad"
            assert regs["present_voltage"]["value"] == pytest.approx(volts) and regs["present_voltage"]["unit"] == "V"
            assert regs["present_temperature"]["value"] == celsius
        assert first["offset"] == 10 and second["offset"] == 24
        assert dissector.counters["missing_replies"] == 0 and dissector.counters["statuses"] == 2


def test_read_echo_in_a_tee_capture_is_not_a_status() -> None:
    request = read(1, 56, 2)
    reply = encode_status(StatusPacket(1, ServoError.NONE, (2048).to_bytes(2, "little")))
    records, dissector = _decode(request + request + reply)
    assert [(r["type"], r.get("echo", False)) for r in records] == [("READ", False), ("READ", True), ("STATUS", False)]
    assert records[2]["fields"]["registers"]["present_position"]["raw"] == 2048
    assert [r["direction"] for r in records] == ["host", "host", "bus"]
    assert dissector.counters["echoes"] == 1


def test_reply_identical_to_its_request() -> None:
    """PING id 1 and its ERR=VOLTAGE reply are the same bytes: a tee shows three copies, a wire capture two."""
    frame = ping(1)
    assert frame == encode_status(StatusPacket(1, ServoError.VOLTAGE, b""))
    records, _ = _decode(frame * 3)
    assert [(r["type"], r.get("echo", False)) for r in records] == [("PING", False), ("PING", True), ("STATUS", False)]
    dissector = StsDissector(None, echo=False)
    records = dissector.feed(frame * 2) + dissector.flush()
    assert [r["type"] for r in records] == ["PING", "STATUS"] and records[1]["fields"]["servo_error"] == ["VOLTAGE"]
    assert dissector.counters["missing_replies"] == 0


def test_write_ack_and_instruction_fields() -> None:
    ack = encode_status(StatusPacket(3, ServoError.OVERLOAD | ServoError.VOLTAGE, b""))
    stream = write_register(3, "goal_speed", -100 * STEP) + ack + offset_cal(3, 1024) + ping(4)
    records, dissector = _decode(stream)
    assert [r["type"] for r in records] == ["WRITE", "STATUS", "OFFSET_CAL", "PING"]
    write_record, ack_record, cal, _ = records
    assert write_record["fields"]["registers"]["goal_speed"]["raw"] == -100 and write_record["code"] == 0x03
    assert write_record["fields"]["registers"]["goal_speed"]["value"] == pytest.approx(-100 * STEP)
    assert ack_record["fields"]["request"] == "WRITE" and ack_record["fields"]["servo_error"] == ["VOLTAGE", "OVERLOAD"]
    assert ack_record["fields"]["servo_error_raw"] == 0x21 and ack_record["code"] is None
    assert cal["fields"]["position"]["raw"] == 1024
    assert dissector.counters["missing_replies"] == 1  # the PING's reply never came


def test_sync_write_fields() -> None:
    stream = sync_write_registers("goal_speed", {1: 1000 * STEP, 2: -1000 * STEP})
    (record,), _ = _decode(stream)
    assert record["type"] == "SYNC_WRITE" and record["fields"]["address"] == 46 and record["fields"]["length"] == 2
    servos = record["fields"]["servos"]
    assert [(s["id"], s["registers"]["goal_speed"]["raw"]) for s in servos] == [(1, 1000), (2, -1000)]


def test_a_read_of_more_than_128_bytes_decodes_by_register() -> None:
    """READ 0x00, 130: the whole memory table and beyond (Feetech's SDK accepts replies up to LEN 250)."""
    data = bytearray(130)
    data[56:58] = (2048).to_bytes(2, "little")
    request = read(1, 0x00, 130)
    reply = encode_status(StatusPacket(1, ServoError.NONE, bytes(data)))
    for direction, stream in ((None, request + request + reply), ("bus", reply)):
        records, _ = _decode(stream, direction, chunk=7)
        status = records[-1]
        assert status["type"] == "STATUS" and status["length"] == 136 and status["fields"]["data"] == data.hex(" ")
        if direction is None:
            assert status["fields"]["registers"]["present_position"]["raw"] == 2048


def test_errors_and_noise_become_records() -> None:
    bad = bytearray(REPLY_1)
    bad[6] ^= 0x04
    stream = sync_read(56, 8, [1, 2]) + b"\x00\x13" + bytes(bad) + REPLY_2 + REPLY_1[:5]
    records, dissector = _decode(stream)
    types = [r["type"] for r in records]
    assert types == ["SYNC_READ", "skipped", "checksum_error", "skipped", "STATUS", "truncated", "skipped"]
    assert records[1] == {"offset": 10, "length": 2, "direction": None, "type": "skipped",
                          "error": "bytes outside any frame", "bytes": "00 13"}
    assert records[2]["offset"] == 12 and records[2]["received"] == 0x55
    assert records[4]["id"] == 2
    assert records[4]["fields"]["registers"]["present_voltage"]["value"] == pytest.approx(11.9)
    assert records[5]["offset"] == len(stream) - 5 and records[5]["length"] == 5
    counters = dissector.counters
    assert counters["checksum_errors"] == 1 and counters["truncated"] == 1 and counters["missing_replies"] == 1
    assert dissector.by_type["STATUS"] == 1


@settings(deadline=None, derandomize=True, database=None, max_examples=200)
@given(
    st.lists(
        st.one_of(
            st.binary(max_size=20),
            st.sampled_from(
                [REPLY_1, REPLY_2, ping(1), read(1, 56, 8), sync_read(56, 8, [1, 2]), b"\xff\xff\xfe\x05\x83"]
            ),
        ),
        max_size=12,
    ),
    st.sampled_from(["host", "bus", None]),
)
def test_dissector_never_raises(pieces: list[bytes], direction: str | None) -> None:
    records, dissector = _decode(b"".join(pieces), direction, chunk=7)
    assert all({"type", "offset"} <= set(r) for r in records)
    assert dissector.counters["frames"] == sum(1 for r in records if "fields" in r)


def test_directions() -> None:
    host, _ = _decode(read(1, 56, 2) + REPLY_1, "host")
    assert [r["type"] for r in host] == ["READ", "skipped"]
    bus, _ = _decode(read(1, 56, 2) + REPLY_1, "bus")
    assert [r["type"] for r in bus] == ["STATUS", "STATUS"]  # an unstripped READ echo is a status packet
    assert "registers" not in bus[1]
    with pytest.raises(ValueError, match="direction"):
        StsDissector("both")  # type: ignore[arg-type]


def test_missing_servo_in_a_sync_read_is_counted() -> None:
    records, dissector = _decode(sync_read(56, 8, [1, 2]) + REPLY_2 + write(1, 40, b"\x01"))
    assert [r["type"] for r in records] == ["SYNC_READ", "STATUS", "WRITE"]
    assert dissector.counters["missing_replies"] == 1 and dissector.counters["unsolicited_replies"] == 0
    records, dissector = _decode(REPLY_2)
    assert dissector.counters["unsolicited_replies"] == 1 and "registers" not in records[0]["fields"]


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_sts_capture", ROOT / "tools/captures/make_sts_capture.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_capture_file_is_reproducible_and_decodes() -> None:
    gen = _generator()
    data = (ROOT / "tools/captures/sts_bus.bin").read_bytes()
    assert gen.build() == data
    records, dissector = _decode(data, chunk=4096)
    cycles, servos = gen.CYCLES, len(gen.IDS)
    by_type = dissector.by_type
    assert by_type["SYNC_WRITE"] == by_type["SYNC_READ"] == cycles
    assert by_type["STATUS"] == cycles * servos - 1
    assert by_type["checksum_error"] == 1
    counters = dissector.counters
    assert counters["missing_replies"] == 1 and counters["unsolicited_replies"] == 0
    assert counters["bytes_skipped"] == cycles // gen.NOISE_EVERY + (6 + 6)  # noise bytes + the damaged reply
    statuses = [r for r in records if r["type"] == "STATUS"]
    assert all(r["fields"]["request"] == "SYNC_READ" for r in statuses)
    positions = [r["fields"]["registers"]["present_position"]["value"] for r in statuses]
    assert all(abs(p - math.pi) < 1.0 for p in positions)
    for chunk in (1, 333):
        again, _ = _decode(data, chunk=chunk)
        assert [r for r in again if r["type"] != "skipped"] == [r for r in records if r["type"] != "skipped"]
        assert sum(r["length"] for r in again if r["type"] == "skipped") == counters["bytes_skipped"]


# -- wire time ---------------------------------------------------------------------------------------------------


def test_wire_sizes_match_protocols_md() -> None:
    assert BITS_PER_BYTE == 10
    assert instruction_size(0) == len(ping(1)) and instruction_size(2) == len(read(1, 56, 2))
    assert status_size(8) == len(REPLY_1)
    assert sync_write_size(6, 2) == 26 == len(sync_write_registers("goal_speed", dict.fromkeys(range(1, 7), 0.0)))
    assert sync_read_request_size(6) == 14 == len(sync_read(56, 6, range(1, 7)))
    assert sync_read_reply_size(6, 6) == 72
    assert sync_read_reply_size(6, 8) == 84
    assert wire_time_s(26, 1_000_000) == pytest.approx(260e-6)
    assert sync_cycle_time_s(6, 2, 8, 1_000_000) == pytest.approx(1.24e-3)
    assert sync_cycle_time_s(6, 2, 8, 500_000) > 2e-3  # does not fit a 500 Hz period
    assert return_delay_s(250) == pytest.approx(500e-6)
    assert sync_cycle_time_s(6, 2, 8, 1_000_000, return_delay_s(250)) == pytest.approx(1.24e-3 + 3e-3)


def test_wire_refuses_impossible_frames() -> None:
    for call in (
        lambda: sync_write_size(100, 2),
        lambda: sync_write_size(0, 2),
        lambda: instruction_size(254),
        lambda: status_size(-1),
        lambda: wire_time_s(10, 0),
        lambda: sync_cycle_time_s(6, 2, 8, 1e6, -1.0),
    ):
        with pytest.raises(EncodeError):
            call()
    assert instruction_size(253) == 259
