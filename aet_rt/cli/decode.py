"""``aet-decode``: dissect a capture of one device protocol into JSON lines.

Each record is one JSON object per line: the byte offset in the capture, the frame type, fields in engineering
units and raw, and separate records for checksum errors, resync skips and a truncated tail. ``--summary``
prints one JSON object of counts instead. The capture is read in chunks, so captures of any size stream.
The keys are the same for every protocol (:mod:`protocols.dissection`; summarised in :data:`SCHEMA`).
"""

from __future__ import annotations

import argparse
import importlib
import io
import json
import math
import sys
from collections import Counter
from collections.abc import Iterator
from typing import IO, Any, Protocol

from aet_rt.cli.hexinput import HexLineTooLong, SqueezedDumpError, capped_lines, hex_chunks

CHUNK = 1 << 16

PROTOCOLS: dict[str, tuple[str, str]] = {
    "sts": ("protocols.sts", "StsDissector"),
    "wit": ("protocols.witmotion", "WitStreamDissector"),
    "wit-modbus": ("protocols.witmotion", "ModbusDissector"),
    "mavlink": ("protocols.mavlink", "MavlinkDissector"),
}
"""Protocol name → (module, class), imported only when asked for (python-can ``BACKENDS`` style)."""


SCHEMA = """\
record keys (every protocol; one JSON object per line):
  offset     byte offset of the record's first byte in the capture
  length     number of bytes the record covers
  direction  "host" or "bus" (who sent it); null where the bytes cannot tell
  type       frame name (sts READ/STATUS/..., wit acceleration/command/..., wit-modbus read_request/...,
             mavlink HEARTBEAT/...) or an error: checksum_error, oversize, truncated, skipped
             (bytes dropped; a failed candidate's bytes also appear here), signature_rejected,
             unknown_message, rejected
  code       frames: the protocol's number for the type (STS instruction, WitMotion type byte,
             Modbus function, MAVLink msgid), null where it has none
  id / address / sysid, compid, seq, signed
             frames: the protocol's header (STS servo ID, Modbus slave address, MAVLink source)
  fields     frames: the decoded content; integers as sent under "raw" where the protocol scales
             them (STS registers: {"value": SI, "unit": ..., "raw": register units})
  error      errors: what went wrong; details: expected/received, declared_length, msgid
  bytes      the record's bytes as hex text ("ff ff 01 ...")
"""


class DissectorLike(Protocol):
    def feed(self, data: bytes) -> list[dict[str, Any]]: ...

    def flush(self) -> list[dict[str, Any]]: ...


class UsageError(Exception):
    """Bad arguments or an unreadable input: reported on stderr with exit code 2."""


def load_dissector(protocol: str, direction: str | None) -> DissectorLike:
    try:
        module_name, class_name = PROTOCOLS[protocol]
    except KeyError:
        raise UsageError(f"unknown protocol {protocol!r} (choose from {', '.join(PROTOCOLS)})") from None
    cls = getattr(importlib.import_module(module_name), class_name)
    try:
        dissector: DissectorLike = cls(direction)
    except ValueError as exc:
        raise UsageError(f"{protocol}: {exc}") from exc
    return dissector


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def _default(value: Any) -> Any:
    if isinstance(value, bytes | bytearray | memoryview):
        return bytes(value).hex(" ")
    name = getattr(value, "name", None)
    if isinstance(name, str):  # enums
        return name
    return str(value)


def to_json(record: dict[str, Any]) -> str:
    """One record as a strict JSON line (NaN/inf become strings: JSON has no literal for them)."""
    try:
        return json.dumps(record, allow_nan=False, default=_default, separators=(", ", ": "))
    except ValueError:
        return json.dumps(_jsonable(record), allow_nan=False, default=_default, separators=(", ", ": "))


def _open_chunks(path: str, hex_text: bool) -> Iterator[bytes]:
    try:
        if path == "-":
            binary: IO[bytes] = sys.stdin.buffer
        else:
            binary = open(path, "rb")  # noqa: SIM115 - closed below, after streaming
    except OSError as exc:
        raise UsageError(f"cannot open {path}: {exc.strerror or exc}") from exc
    return _chunks(binary, hex_text, close=path != "-")


def _chunks(binary: IO[bytes], hex_text: bool, close: bool) -> Iterator[bytes]:
    try:
        if hex_text:
            text = io.TextIOWrapper(binary, encoding="utf-8", errors="replace")
            yield from hex_chunks(capped_lines(text), CHUNK)
        else:
            while chunk := binary.read(CHUNK):
                yield chunk
    finally:
        if close:
            binary.close()


def _counters(dissector: object) -> dict[str, Any]:
    counters = getattr(dissector, "counters", None)
    if counters is None:
        return {}
    return dict(counters.as_dict() if hasattr(counters, "as_dict") else counters)


def _summary(args: argparse.Namespace, dissector: object, types: Counter[str], total: int) -> dict[str, Any]:
    summary: dict[str, Any] = {
        "protocol": args.protocol,
        "file": args.file,
        "bytes": total,
        "records": sum(types.values()),
        "by_type": dict(sorted(types.items())),
        "counters": _counters(dissector),
    }
    extra = getattr(dissector, "summary", None)
    if callable(extra):
        summary.update(extra())
    return summary


SKIP_PIECE = 4096
"""Bytes per ``skipped`` record at most: a capture with no frame in it streams in pieces of this size."""


class SkipMerger:
    """Joins contiguous ``skipped`` records and cuts the run into pieces of exactly ``piece`` bytes (the last one
    shorter), so the output never depends on where reads split the garbage, and neither the time per byte nor the
    memory grow with the length of the run."""

    def __init__(self, piece: int = SKIP_PIECE) -> None:
        self._piece = piece
        self._pending: dict[str, Any] | None = None  # a run shorter than one piece, waiting for more

    def push(self, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for record in records:
            pending = self._pending
            if record.get("type") == "skipped":
                if pending is not None and pending["offset"] + pending["length"] == record["offset"]:
                    record = _join(pending, record)
                elif pending is not None:
                    out.append(pending)
                self._pending = self._cut(record, out)
                continue
            if pending is not None:
                out.append(pending)
                self._pending = None
            out.append(record)
        return out

    def close(self) -> list[dict[str, Any]]:
        pending, self._pending = self._pending, None
        return [] if pending is None else [pending]

    def _cut(self, run: dict[str, Any], out: list[dict[str, Any]]) -> dict[str, Any] | None:
        """Append the whole pieces of ``run`` to ``out``; return the rest (None if nothing is left)."""
        length, text, piece = run["length"], run["bytes"], self._piece
        whole = length // piece
        for k in range(whole):  # "aa bb cc": byte i is text[3i:3i+2]
            out.append(dict(run, offset=run["offset"] + k * piece, length=piece,
                            bytes=text[3 * k * piece: 3 * (k + 1) * piece - 1]))
        if whole * piece == length:
            return None
        if whole == 0:
            return dict(run)
        return dict(run, offset=run["offset"] + whole * piece, length=length - whole * piece,
                    bytes=text[3 * whole * piece:])


def _join(first: dict[str, Any], second: dict[str, Any]) -> dict[str, Any]:
    joined = dict(first)
    joined["length"] = first["length"] + second["length"]
    joined["bytes"] = f"{first['bytes']} {second['bytes']}".strip()
    return joined


def _parser() -> argparse.ArgumentParser:
    description = "Dissect a capture of one device protocol into JSON lines (one record per frame or error)."
    parser = argparse.ArgumentParser(prog="aet-decode", description=description, epilog=SCHEMA,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--protocol", required=True, choices=sorted(PROTOCOLS), help="device protocol")
    parser.add_argument("--direction", choices=["host", "bus"], default=None,
                        help="decode only what one side sends: host (requests, commands) or bus (replies, IMU "
                             "output). Default: both interleaved for sts and wit-modbus, the IMU's output for "
                             "wit; mavlink frames name their sender, so it only labels the records")
    parser.add_argument("--summary", action="store_true",
                        help="print one JSON object instead: bytes, records, counts per type, parser counters")
    parser.add_argument("--hex", action="store_true",
                        help="the input is hex text: plain hex, xxd, hexdump -C, od -tx1, or a logic-analyser CSV "
                             "with 0x values; lines of 65536 characters at most")
    parser.add_argument("file", help="capture file, or - for standard input")
    return parser


def run(args: argparse.Namespace, out: IO[str]) -> int:
    dissector = load_dissector(args.protocol, args.direction)
    types: Counter[str] = Counter()
    merger = SkipMerger()
    total = 0
    for chunk in _open_chunks(args.file, args.hex):
        total += len(chunk)
        records = merger.push(dissector.feed(chunk))
        types.update(r.get("type", "?") for r in records)
        if not args.summary and records:
            out.write("\n".join(to_json(r) for r in records) + "\n")
    tail = merger.push(dissector.flush()) + merger.close()
    types.update(r.get("type", "?") for r in tail)
    if not args.summary:
        out.writelines(to_json(r) + "\n" for r in tail)
    else:
        out.write(to_json(_summary(args, dissector, types, total)) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 usage or input error)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return run(args, sys.stdout)
    except (UsageError, SqueezedDumpError, HexLineTooLong) as exc:
        print(f"aet-decode: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `aet-decode ... | head`: the reader left, nothing is wrong
        return 0
    except OSError as exc:  # a read error mid-capture
        print(f"aet-decode: reading {args.file}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
