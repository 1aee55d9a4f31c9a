"""The record schema every capture dissector behind ``aet-decode`` follows, whatever the protocol.

A record is a JSON-ready dict; its keys come in this order:

- ``offset``: stream offset of its first byte; ``length``: its byte count;
- ``direction``: ``"host"`` or ``"bus"`` (who sent it), None where the bytes cannot tell;
- ``type``: the frame's name (``READ``, ``STATUS``, ``acceleration``, ``read_request``, ``HEARTBEAT`` …) or an
  error type from :data:`ERROR_TYPES`;
- frames: ``code`` (the protocol's number for the type: STS instruction, WitMotion type byte, Modbus function,
  MAVLink msgid; None where there is none), the protocol's header keys (STS ``id``, Modbus ``address``, MAVLink
  ``sysid``/``compid``/``seq``/``signed`` …), then ``fields``: the decoded content (raw integers as sent under
  ``raw`` where a protocol scales them);
- errors: ``error`` (what went wrong, in words) and its details (``expected``/``received`` checksums,
  ``declared_length``, ``msgid``);
- last, ``bytes``: the record's bytes as hex text (``"ff ff 01 …"``).
"""

from __future__ import annotations

from typing import Any

from protocols.stream import ChecksumMismatch, Oversize, Skipped, Truncated

Record = dict[str, Any]

ERROR_TYPES = (
    "checksum_error",
    "oversize",
    "truncated",
    "skipped",
    "signature_rejected",
    "unknown_message",
    "rejected",
)
"""Record types that are not frames; the bytes of a failed candidate also appear in a ``skipped`` record."""


def frame_record(
    offset: int,
    raw: bytes,
    direction: str | None,
    kind: str,
    code: int | None,
    header: Record,
    fields: Record,
    annotations: Record | None = None,
) -> Record:
    """A decoded frame; ``annotations`` (units, enum names …) go between ``fields`` and ``bytes``."""
    record: Record = {"offset": offset, "length": len(raw), "direction": direction, "type": kind, "code": code}
    record.update(header)
    record["fields"] = fields
    if annotations:
        record.update(annotations)
    record["bytes"] = raw.hex(" ")
    return record


def error_record(offset: int, raw: bytes, direction: str | None, kind: str, error: str, **details: Any) -> Record:
    record: Record = {"offset": offset, "length": len(raw), "direction": direction, "type": kind, "error": error}
    record.update(details)
    record["bytes"] = raw.hex(" ")
    return record


def stream_error_record(event: ChecksumMismatch | Oversize | Skipped | Truncated, direction: str | None) -> Record:
    """A record for one of the stream events every parser reports (:mod:`protocols.stream`)."""
    if isinstance(event, ChecksumMismatch):
        text = f"checksum {event.received:#x}, computed {event.expected:#x}"
        return error_record(event.offset, event.raw, direction, "checksum_error", text, expected=event.expected,
                            received=event.received)
    if isinstance(event, Oversize):
        return error_record(event.offset, event.raw, direction, "oversize", f"impossible length {event.length}",
                            declared_length=event.length)
    if isinstance(event, Truncated):
        return error_record(event.offset, event.raw, direction, "truncated", "the capture ends inside a frame")
    return error_record(event.offset, event.raw, direction, "skipped", "bytes outside any frame")
