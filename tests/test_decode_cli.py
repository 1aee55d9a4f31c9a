"""aet-decode end to end on every capture in tools/captures: JSON lines, offsets, streaming, hex input, errors."""

from __future__ import annotations

import io
import json
import re
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

from aet_rt.cli import decode
from tests.external import require_tool

CAPTURES = Path(__file__).resolve().parents[1] / "tools" / "captures"
DUMPS = Path(__file__).resolve().parent / "golden"
_PREFIXES = [("wit_modbus", "wit-modbus"), ("wit_", "wit"), ("sts_", "sts"), ("mavlink_", "mavlink")]


def _protocol_of(name: str) -> str | None:
    return next((protocol for prefix, protocol in _PREFIXES if name.startswith(prefix)), None)


# Every capture in tools/captures, by file-name prefix: a new capture is decoded end to end without editing here.
CASES = [(_protocol_of(p.name), p.name, []) for p in sorted(CAPTURES.glob("*.bin"))]


def test_every_capture_has_a_protocol() -> None:
    assert {"sts_bus.bin", "wit_stream.bin", "wit_modbus.bin", "mavlink_flight.bin"} <= {name for _, name, _ in CASES}
    assert all(protocol is not None for protocol, _, _ in CASES), CASES
_HEX_TEXT = re.compile(r"^[0-9a-f]{2}( [0-9a-f]{2})*$")


def _run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, list[dict[str, Any]], str]:
    code = decode.main(argv)
    captured = capsys.readouterr()
    return code, [json.loads(line) for line in captured.out.splitlines()], captured.err


def _frame_bytes(record: dict[str, Any]) -> bytes | None:
    """The record's bytes as it shows them (``bytes``, the same key for every protocol)."""
    value = record.get("bytes")
    if isinstance(value, str) and _HEX_TEXT.match(value):
        return bytes.fromhex(value)
    return None


_ERRORS = {"checksum_error", "oversize", "truncated", "skipped", "signature_rejected", "unknown_message", "rejected"}


@pytest.mark.parametrize(("protocol", "name", "extra"), CASES)
def test_every_protocol_uses_the_same_record_keys(capsys: pytest.CaptureFixture[str], protocol: str, name: str,
                                                  extra: list[str]) -> None:
    """offset, length, direction, type first; frames: code ... fields; errors: error; bytes last (see --help)."""
    _, records, _ = _run(capsys, ["--protocol", protocol, *extra, str(CAPTURES / name)])
    frames = errors = 0
    for record in records:
        keys = list(record)
        assert keys[:4] == ["offset", "length", "direction", "type"] and keys[-1] == "bytes", record
        assert record["direction"] in ("host", "bus", None)
        assert record["length"] == len(record["bytes"].split())
        if record["type"] in _ERRORS:
            errors += 1
            assert keys[4] == "error" and isinstance(record["error"], str) and "fields" not in record, record
        else:
            frames += 1
            assert keys[4] == "code" and isinstance(record["fields"], dict) and "error" not in record, record
            assert record["code"] is None or isinstance(record["code"], int)
    assert frames > 100 and errors >= 1


def test_help_documents_the_record_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert decode.main(["--help"]) == 0
    text = capsys.readouterr().out
    for key in ("offset", "length", "direction", "type", "code", "fields", "error", "bytes"):
        assert f"\n  {key} " in text, key


@pytest.mark.parametrize(("protocol", "name", "extra"), CASES)
def test_records_point_at_their_bytes(capsys: pytest.CaptureFixture[str], protocol: str, name: str,
                                      extra: list[str]) -> None:
    path = CAPTURES / name
    data = path.read_bytes()
    code, records, err = _run(capsys, ["--protocol", protocol, *extra, str(path)])
    assert code == 0 and err == ""
    assert len(records) > 100
    offsets = [r["offset"] for r in records]
    assert offsets == sorted(offsets) and offsets[0] >= 0 and offsets[-1] < len(data)
    with_bytes = 0
    for record in records:
        raw = _frame_bytes(record)
        if raw is not None:
            assert data[record["offset"] : record["offset"] + len(raw)] == raw, record
            with_bytes += 1
    assert with_bytes == len(records)
    kinds = Counter(r["type"] for r in records)
    assert kinds["checksum_error"] >= 1  # every capture holds at least one damaged frame
    assert sum(n for k, n in kinds.items() if k not in {"checksum_error", "skipped", "truncated"}) > 100


@pytest.mark.parametrize(("protocol", "name", "extra"), CASES)
def test_output_does_not_depend_on_read_size(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
                                             protocol: str, name: str, extra: list[str]) -> None:
    argv = ["--protocol", protocol, *extra, str(CAPTURES / name)]
    _, whole, _ = _run(capsys, argv)
    monkeypatch.setattr(decode, "CHUNK", 7)
    _, chunked, _ = _run(capsys, argv)
    assert chunked == whole


@pytest.mark.parametrize(("protocol", "name", "extra"), CASES)
def test_summary_counts_match_the_records(capsys: pytest.CaptureFixture[str], protocol: str, name: str,
                                          extra: list[str]) -> None:
    path = CAPTURES / name
    _, records, _ = _run(capsys, ["--protocol", protocol, *extra, str(path)])
    code, summary, _ = _run(capsys, ["--protocol", protocol, "--summary", *extra, str(path)])
    assert code == 0 and len(summary) == 1
    assert summary[0]["by_type"] == dict(Counter(r["type"] for r in records))
    assert summary[0]["bytes"] == path.stat().st_size
    assert summary[0]["counters"]["checksum_errors"] == summary[0]["by_type"]["checksum_error"]


def test_mavlink_capture_agrees_with_pymavlink(capsys: pytest.CaptureFixture[str]) -> None:
    path = CAPTURES / "mavlink_flight.bin"
    ref = common.MAVLink(None, 0, 0)
    ref.robust_parsing = True
    expected = [(m.get_type(), m.get_srcSystem(), m.get_srcComponent(), m.get_seq())
                for m in ref.parse_buffer(path.read_bytes()) or [] if m.get_type() != "BAD_DATA"]
    _, records, _ = _run(capsys, ["--protocol", "mavlink", str(path)])
    got = [(r["type"], r["sysid"], r["compid"], r["seq"]) for r in records if "sysid" in r]
    assert got == expected
    kinds = {r["type"] for r in records}
    assert {"HEARTBEAT", "ATTITUDE_QUATERNION", "SCALED_IMU", "ODOMETRY", "SET_ATTITUDE_TARGET", "COMMAND_LONG",
            "COMMAND_ACK"} <= kinds
    _, summary, _ = _run(capsys, ["--protocol", "mavlink", "--summary", str(path)])
    assert summary[0]["sources"]["1:1"]["lost"] == 2  # the corrupted frame and the dropped one


def test_mavlink_capture_agrees_with_mavutil(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
                                             tmp_path: Path) -> None:
    """mavutil (what MAVProxy reads links with) sees the same frames and the same packet loss."""
    from pymavlink import mavutil

    monkeypatch.setenv("MAVLINK20", "1")
    raw = tmp_path / "flight.raw"  # a .bin suffix would make mavutil read it as a DataFlash log
    raw.write_bytes((CAPTURES / "mavlink_flight.bin").read_bytes())
    link = mavutil.mavlink_connection(str(raw), notimestamps=True, dialect="all", robust_parsing=True)
    seen: Counter[str] = Counter()
    while (msg := link.recv_match(blocking=False)) is not None:
        seen[msg.get_type()] += 1
    link.close()
    _, summary, _ = _run(capsys, ["--protocol", "mavlink", "--summary", str(CAPTURES / "mavlink_flight.bin")])
    ours = summary[0]
    assert seen.pop("BAD_DATA") == ours["counters"]["checksum_errors"] == 1
    assert dict(seen) == {k: v for k, v in ours["by_type"].items() if k.isupper()}
    assert link.mav_count == ours["counters"]["frames"] and link.mav_loss == ours["counters"]["lost"] == 2


def _as_logic_analyser_csv(data: bytes) -> str:
    lines = ["Time [s],Value,Parity Error,Framing Error"]
    lines += [f"{i * 1e-5:.6f},0x{b:02X},," for i, b in enumerate(data)]
    return "\n".join(lines) + "\n"


def _as_hex_dump(data: bytes) -> str:
    return "\n".join(f"{i:08x}: " + data[i : i + 16].hex(" ") for i in range(0, len(data), 16)) + "\n"


def _as_hexdump_c(data: bytes) -> str:
    lines = []
    for i in range(0, len(data), 16):
        row = data[i : i + 16]
        left, right = row[:8].hex(" "), row[8:].hex(" ")
        text = "".join(chr(b) if 32 <= b < 127 else "." for b in row)
        lines.append(f"{i:08x}  {left:<23}  {right:<23}  |{text}|")
    return "\n".join([*lines, f"{len(data):08x}"]) + "\n"


def _as_xxd(data: bytes) -> str:
    lines = []
    for i in range(0, len(data), 16):
        row = data[i : i + 16]
        groups = " ".join(row[j : j + 2].hex() for j in range(0, len(row), 2))
        text = "".join(chr(b) if 32 <= b < 127 else "." for b in row)
        lines.append(f"{i:08x}: {groups:<39}  {text}")
    return "\n".join(lines) + "\n"


def _as_od(data: bytes) -> str:
    lines = [f"{i:07o} " + data[i : i + 16].hex(" ") for i in range(0, len(data), 16)]
    return "\n".join([*lines, f"{len(data):07o}"]) + "\n"


@pytest.mark.parametrize("render", [_as_logic_analyser_csv, _as_hex_dump, _as_hexdump_c, _as_xxd, _as_od,
                                    lambda d: d.hex() + "\n"])
def test_hex_text_input_decodes_like_binary(capsys: pytest.CaptureFixture[str], tmp_path: Path, render: Any) -> None:
    source = CAPTURES / "mavlink_flight.bin"
    data = source.read_bytes()[:4001]
    binary, text = tmp_path / "cap.bin", tmp_path / "cap.txt"
    binary.write_bytes(data)
    text.write_text(render(data))
    _, from_binary, _ = _run(capsys, ["--protocol", "mavlink", str(binary)])
    _, from_text, _ = _run(capsys, ["--protocol", "mavlink", "--hex", str(text)])
    assert from_text == from_binary and len(from_text) > 10


# What `hexdump -C sample` and `xxd sample` print, stored so that the renderers are checked where neither tool is
# installed; the second test checks the stored files against the tools themselves.
_SAMPLE = bytes(range(256)) + b"\x55\x51" * 9
_TOOL_DUMPS: dict[str, tuple[list[str], Any, str]] = {
    "hexdump": (["-C"], _as_hexdump_c, "hexdump_C.txt"),
    "xxd": ([], _as_xxd, "xxd.txt"),
}


@pytest.mark.parametrize("tool", list(_TOOL_DUMPS))
def test_hex_renderers_write_what_the_real_tools_print(tool: str) -> None:
    _, render, name = _TOOL_DUMPS[tool]
    stored = (DUMPS / name).read_text(encoding="utf-8")
    assert render(_SAMPLE) == stored
    assert next(decode.hex_chunks(stored.splitlines())) == _SAMPLE


@pytest.mark.parametrize("tool", list(_TOOL_DUMPS))
def test_stored_dumps_are_what_the_tools_print(tool: str, tmp_path: Path) -> None:
    import subprocess

    exe = require_tool(tool)
    args, _, name = _TOOL_DUMPS[tool]
    sample = tmp_path / "sample.bin"
    sample.write_bytes(_SAMPLE)
    real = subprocess.run([exe, *args, str(sample)], capture_output=True, text=True, check=True).stdout
    assert real == (DUMPS / name).read_text(encoding="utf-8")


def test_squeezed_hexdump_is_refused_not_misread(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    text = tmp_path / "squeezed.txt"
    text.write_text("00000000  00 00 00 00 00 00 00 00  00 00 00 00 00 00 00 00  |................|\n*\n00000040\n")
    code, _, err = _run(capsys, ["--protocol", "mavlink", "--hex", str(text)])
    assert code == 2 and "-v" in err


def test_stdin(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    data = (CAPTURES / "wit_stream.bin").read_bytes()

    class Stdin:
        buffer = io.BytesIO(data)

    monkeypatch.setattr("sys.stdin", Stdin())
    code, records, _ = _run(capsys, ["--protocol", "wit", "-"])
    _, from_file, _ = _run(capsys, ["--protocol", "wit", str(CAPTURES / "wit_stream.bin")])
    assert code == 0 and records == from_file


def test_direction_selects_the_parser(capsys: pytest.CaptureFixture[str]) -> None:
    path = CAPTURES / "sts_bus.bin"
    _, mixed, _ = _run(capsys, ["--protocol", "sts", str(path)])
    _, bus, _ = _run(capsys, ["--protocol", "sts", "--direction", "bus", str(path)])
    assert Counter(r["type"] for r in bus)["STATUS"] >= Counter(r["type"] for r in mixed)["STATUS"]
    assert bus != mixed


def test_errors_exit_2_with_a_message(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = _run(capsys, ["--protocol", "can", str(CAPTURES / "sts_bus.bin")])
    assert code == 2 and "can" in err
    code, _, err = _run(capsys, ["--protocol", "sts", str(tmp_path / "missing.bin")])
    assert code == 2 and "missing.bin" in err and "Traceback" not in err
    code, _, err = _run(capsys, ["--protocol", "sts", str(tmp_path)])
    assert code == 2 and "cannot open" in err
    code, _, err = _run(capsys, ["--protocol", "mavlink", "--direction", "sideways", "x"])
    assert code == 2


def test_empty_capture(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    code, records, _ = _run(capsys, ["--protocol", "mavlink", str(empty)])
    assert code == 0 and records == []
    code, summary, _ = _run(capsys, ["--protocol", "mavlink", "--summary", str(empty)])
    assert summary[0]["records"] == 0 and summary[0]["bytes"] == 0
