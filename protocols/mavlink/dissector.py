"""JSON-ready records of a MAVLink byte stream, for ``aet-decode`` and capture analysis.

Records follow :mod:`protocols.dissection`: ``code`` is the msgid, the header keys ``sysid``, ``compid``,
``seq``, ``signed`` (and the signature's ``link_id``, ``signature_timestamp``, ``signature_verified``), ``fields``
the message's fields as sent, then ``units``, ``si`` (non-SI fields converted) and ``enums`` (names of values).
``direction`` is the one the dissector was given (a MAVLink frame names its sender in sysid/compid instead).
"""

from __future__ import annotations

import math
from typing import Any

from protocols.dissection import error_record, frame_record, stream_error_record
from protocols.mavlink.codec import MavlinkCodec
from protocols.mavlink.dialect import IFLAG_SIGNED, enum_label
from protocols.mavlink.events import MavlinkCounters, MavlinkEvent, SignatureRejected, UnknownMessage
from protocols.mavlink.signing import SigningPolicy
from protocols.stream import ChecksumMismatch, Located, Skipped, Truncated

Record = dict[str, Any]

_G = 9.80665
_TO_SI: dict[str, tuple[float, str]] = {
    "us": (1e-6, "s"), "ms": (1e-3, "s"), "mm": (1e-3, "m"), "cm": (1e-2, "m"), "cm/s": (1e-2, "m/s"),
    "mm/s": (1e-3, "m/s"), "deg": (math.pi / 180, "rad"), "cdeg": (math.pi / 18000, "rad"),
    "degE7": (1e-7, "deg"), "mG": (_G * 1e-3, "m/s/s"), "mrad/s": (1e-3, "rad/s"), "mgauss": (1e-7, "T"),
    "gauss": (1e-4, "T"), "cdegC": (1e-2, "degC"), "mV": (1e-3, "V"), "cV": (1e-2, "V"), "cA": (1e-2, "A"),
    "mA": (1e-3, "A"), "hPa": (100.0, "Pa"), "kPa": (1000.0, "Pa"), "mAh": (3.6, "C"), "c%": (1e-2, "%"),
    "rpm": (2 * math.pi / 60, "rad/s"),
}
"""MAVLink field unit → (factor, SI unit); latitude/longitude go to degrees, the unit people read."""


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # "nan", "inf": JSON has no literal for them and MAVLink uses NaN as "unset"
    if isinstance(value, bytes | bytearray):
        return value.hex()
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    return value


def message_record(offset: int, msg: Any, direction: str | None = None) -> Record:
    """One decoded frame: header facts, fields (in the units the message defines), units and enum names."""
    header = msg.get_header()
    buf = bytes(msg.get_msgbuf())
    fields = {name: _json_value(msg.format_attr(name)) for name in msg.get_fieldnames()}
    head: Record = {
        "sysid": header.srcSystem,
        "compid": header.srcComponent,
        "seq": header.seq,
        "signed": bool(header.incompat_flags & IFLAG_SIGNED),
    }
    if head["signed"]:
        head["link_id"] = buf[-13]
        head["signature_timestamp"] = int.from_bytes(buf[-12:-6], "little")
        head["signature_verified"] = bool(msg.get_signed())  # False when the dissector has no key
    notes: Record = {}
    units = {k: v for k, v in msg.fieldunits_by_name.items() if v}
    if units:
        notes["units"] = units
        si = _si_values(fields, units)
        if si:
            notes["si"] = si
    enums = _enum_names(msg, fields)
    if enums:
        notes["enums"] = enums
    return frame_record(offset, buf, direction, msg.get_type(), header.msgId, head, fields, notes)


def _si_values(fields: Record, units: dict[str, str]) -> Record:
    """Fields whose unit is not SI, converted: {field: [value, unit]} (arrays element-wise)."""
    out: Record = {}
    for name, unit in units.items():
        conversion = _TO_SI.get(unit)
        value = fields.get(name)
        if conversion is None or value is None:
            continue
        factor, si_unit = conversion
        if isinstance(value, list):
            out[name] = [[v * factor if isinstance(v, int | float) else v for v in value], si_unit]
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[name] = [value * factor, si_unit]
    return out


def _enum_names(msg: Any, fields: Record) -> Record:
    names: Record = {}
    for field, enum_name in msg.fieldenums_by_name.items():
        value = fields.get(field)
        if isinstance(value, int):
            label = enum_label(enum_name, value, msg.fielddisplays_by_name.get(field) == "bitmask")
            if label is not None:
                names[field] = label
    return names


def event_record(event: MavlinkEvent, direction: str | None = None) -> Record:
    """A frame or an error event as a record (the schema of :mod:`protocols.dissection`)."""
    if isinstance(event, Located):
        return message_record(event.offset, event.frame, direction)
    if isinstance(event, ChecksumMismatch | Skipped | Truncated):
        return stream_error_record(event, direction)
    offset, raw = event.offset, event.raw
    if isinstance(event, SignatureRejected):
        return error_record(offset, raw, direction, "signature_rejected", event.reason, msgid=event.msgid)
    if isinstance(event, UnknownMessage):
        text = f"message id {event.msgid} is not in the dialect"
        return error_record(offset, raw, direction, "unknown_message", text, msgid=event.msgid)
    return error_record(offset, raw, direction, "rejected", event.reason)


class MavlinkDissector:
    """MAVLink stream → records. ``direction`` is accepted for a uniform CLI; MAVLink frames carry their source."""

    def __init__(self, direction: str | None = None, *, signing: SigningPolicy | None = None) -> None:
        if direction not in ("host", "bus", None):
            raise ValueError(f"direction must be 'host', 'bus' or None, not {direction!r}")
        self.direction = direction
        self._codec = MavlinkCodec(0, 0, signing=signing)

    @property
    def counters(self) -> MavlinkCounters:
        return self._codec.counters

    def feed(self, data: bytes | bytearray | memoryview) -> list[Record]:
        return [event_record(e, self.direction) for e in self._codec.feed_events(data)]

    def flush(self) -> list[Record]:
        return [event_record(e, self.direction) for e in self._codec.flush()]

    def summary(self) -> Record:
        """Per-source frame and loss counts, beyond the flat counters."""
        return {"sources": self.counters.sources()}
