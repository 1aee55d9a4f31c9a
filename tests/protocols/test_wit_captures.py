"""The committed WitMotion capture files: regenerated bit for bit by their script, decoded to its truth, and
rendered to JSON-ready records by the dissectors aet-decode uses."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

from protocols.witmotion import (
    AngleFrame,
    ModbusDissector,
    ModbusParser,
    ReadResponse,
    WitParser,
    WitStreamDissector,
    configure_sequence,
    encode_output_rate,
)

CAPTURES = Path(__file__).resolve().parents[2] / "tools" / "captures"


@pytest.fixture(scope="module")
def maker() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_wit_capture", CAPTURES / "make_wit_capture.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_wit_capture"] = module
    spec.loader.exec_module(module)
    return module


def test_stream_capture_is_reproducible_and_decodes_to_truth(maker: ModuleType) -> None:
    capture = maker.make_stream()
    data = (CAPTURES / "wit_stream.bin").read_bytes()
    assert data == capture.data
    parser = WitParser()
    frames = parser.feed(data)
    assert frames == capture.frames
    assert parser.counters.checksum_errors >= capture.corrupted
    assert 11 * len(frames) + parser.counters.bytes_skipped == len(data)
    # 3 frame types at 200 Hz for 3 s, minus the damaged ones
    assert len(frames) + capture.corrupted == 3 * 200 * 3
    angles = [f for f in frames if isinstance(f, AngleFrame)]
    assert max(abs(f.angles_deg[0]) for f in angles) == pytest.approx(25.0, abs=0.1)


def test_modbus_capture_is_reproducible_and_decodes_to_truth(maker: ModuleType) -> None:
    capture = maker.make_modbus()
    data = (CAPTURES / "wit_modbus.bin").read_bytes()
    assert data == capture.data
    parser = ModbusParser()
    frames = parser.feed(data)
    assert parser.flush() == []
    assert frames == capture.frames
    replies = [f for f in frames if isinstance(f, ReadResponse)]
    assert {r.address for r in replies} == {0x50, 0x51, 0x52}
    assert all(r.start == 0x34 for r in replies)
    assert parser.counters.checksum_errors >= 1


def test_stream_dissector_records_are_json_and_cover_the_file() -> None:
    data = (CAPTURES / "wit_stream.bin").read_bytes()
    dissector = WitStreamDissector("bus")
    records = [r for i in range(0, len(data), 500) for r in dissector.feed(data[i : i + 500])] + dissector.flush()
    json.dumps(records)
    kinds = {r["type"] for r in records}
    assert {"acceleration", "angular_rate", "angle", "checksum_error", "skipped"} <= kinds
    first = next(r for r in records if r["type"] == "acceleration")
    assert set(first) >= {"offset", "length", "direction", "type", "code", "fields", "bytes"}
    assert first["code"] == 0x51 and first["direction"] == "bus" and first["length"] == 11
    assert set(first["fields"]) == {"acceleration_g", "acceleration_mps2", "temperature_c", "raw"}
    assert set(first["fields"]["raw"]) == {"ax", "ay", "az", "temperature"}
    covered = sum(len(r["bytes"].split()) for r in records if r["type"] not in ("checksum_error",))
    assert covered == len(data)
    assert dissector.counters.frames == sum(1 for r in records if r["type"] not in ("checksum_error", "skipped"))


def test_command_dissector() -> None:
    data = b"".join(configure_sequence(encode_output_rate(200)))
    records = WitStreamDissector("host").feed(data)
    assert [r["fields"].get("meaning") for r in records] == ["unlock", "HZ_200", "save"]
    assert records[1]["fields"]["register_name"] == "RRATE" and records[1]["offset"] == 5
    assert {r["direction"] for r in records} == {"host"}


def test_modbus_dissector_records() -> None:
    data = (CAPTURES / "wit_modbus.bin").read_bytes()
    dissector = ModbusDissector(None)
    records = dissector.feed(data) + dissector.flush()
    json.dumps(records)
    kinds = {r["type"] for r in records}
    assert {"read_request", "read_response", "write_request", "write_response", "exception", "checksum_error"} <= kinds
    reply = next(r for r in records if r["type"] == "read_response")
    fields = reply["fields"]
    assert fields["start"] == 0x34 and "roll_deg" in fields and len(fields["raw"]["values"]) == 12
    assert reply["code"] == 0x03 and reply["direction"] == "bus" and reply["address"] == 0x50
    exception = next(r for r in records if r["type"] == "exception")
    assert exception["code"] == 0x83 and exception["fields"]["exception_code"] == 2
    with pytest.raises(ValueError):
        ModbusDissector("sideways")  # type: ignore[arg-type]
