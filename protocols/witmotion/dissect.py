"""JSON-ready records of WitMotion traffic, for the capture decoder ``aet-decode``.

Records follow :mod:`protocols.dissection`: output frames (``direction`` bus, ``code`` the type byte 0x50–0x5A)
and command frames (host, ``type`` command) carry their engineering values in ``fields`` and the integers as
sent in ``fields.raw``; Modbus frames add the slave ``address`` and ``code`` = function byte. Checksum errors,
skipped garbage and a truncated tail are records of their own.
"""

from __future__ import annotations

from typing import Any, Literal

from protocols.dissection import frame_record as record_of_frame
from protocols.dissection import stream_error_record
from protocols.stream import ChecksumMismatch, Located, ParserCounters, Skipped, Truncated
from protocols.witmotion.commands import (
    UNLOCK_KEY,
    BaudRate,
    Calibration,
    CommandParser,
    Orientation,
    OutputRate,
    RegisterWrite,
)
from protocols.witmotion.frames import FrameType, UnknownFrame, WitFrame, frame_type_of
from protocols.witmotion.modbus import ExceptionResponse, ModbusFrame, ReadRequest, ReadResponse, WriteRequest
from protocols.witmotion.modbus_parser import Direction, ModbusParser
from protocols.witmotion.parser import WitParser
from protocols.witmotion.registers import Register, register_name

Record = dict[str, Any]


def _event_record(event: object, direction: str | None) -> Record:
    if isinstance(event, ChecksumMismatch | Skipped | Truncated):
        return stream_error_record(event, direction)
    raise TypeError(f"not a stream event: {event!r}")


def frame_record(offset: int, frame: WitFrame, raw: bytes) -> Record:
    kind = frame_type_of(frame)
    name = "unknown" if isinstance(frame, UnknownFrame) else FrameType(kind).name.lower()
    fields = dict(frame.units())
    fields["raw"] = dict(zip(frame.RAW_NAMES, frame.raw, strict=True))
    return record_of_frame(offset, raw, "bus", name, kind, {}, fields)


def _command_meaning(command: RegisterWrite) -> str | list[str] | None:
    reg, value = command.register, command.value
    table: dict[int, type[OutputRate] | type[BaudRate] | type[Calibration] | type[Orientation]] = {
        Register.RRATE: OutputRate,
        Register.BAUD: BaudRate,
        Register.CALSW: Calibration,
        Register.ORIENT: Orientation,
    }
    if reg in table:
        try:
            return table[reg](value).name
        except ValueError:
            return None
    if reg == Register.KEY:
        return "unlock" if value == UNLOCK_KEY else None
    if reg == Register.SAVE:
        return {0x0000: "save", 0x00FF: "restart", 0x0001: "factory_defaults"}.get(value)
    if reg == Register.RSW:
        return [FrameType(0x50 + b).name for b in range(11) if value >> b & 1]
    if reg == Register.READADDR:
        return f"read {register_name(value)} .. +3" if value < 0x90 else None
    return None


def command_record(offset: int, command: RegisterWrite, raw: bytes) -> Record:
    fields: Record = {"register": command.register, "register_name": command.name, "value": command.value}
    meaning = _command_meaning(command)
    if meaning is not None:
        fields["meaning"] = meaning
    fields["raw"] = {"register": command.register, "dl": command.value & 0xFF, "dh": command.value >> 8}
    return record_of_frame(offset, raw, "host", "command", None, {}, fields)


class WitStreamDissector:
    """Stream protocol: ``direction`` ``"bus"`` or None = the IMU's output, ``"host"`` = command frames."""

    def __init__(self, direction: Literal["host", "bus"] | None = None) -> None:
        if direction not in ("host", "bus", None):
            raise ValueError(f"direction must be 'host', 'bus' or None, not {direction!r}")
        self.direction = direction
        self._parser: WitParser | CommandParser = CommandParser() if direction == "host" else WitParser()

    @property
    def counters(self) -> ParserCounters:
        return self._parser.counters

    def feed(self, data: bytes | bytearray | memoryview) -> list[Record]:
        return [self._record(e) for e in self._parser.feed_events(data)]

    def flush(self) -> list[Record]:
        return [self._record(e) for e in self._parser.flush()]

    def _record(self, event: object) -> Record:
        if isinstance(event, Located):
            if isinstance(event.frame, RegisterWrite):
                return command_record(event.offset, event.frame, event.raw)
            return frame_record(event.offset, event.frame, event.raw)
        return _event_record(event, self.direction or "bus")


def modbus_record(offset: int, frame: ModbusFrame, raw: bytes) -> Record:
    fields: Record
    if isinstance(frame, ReadRequest):
        kind, direction = "read_request", "host"
        fields = {"start": frame.start, "start_name": register_name(frame.start), "count": frame.count}
        fields["raw"] = {"start": frame.start, "count": frame.count}
    elif isinstance(frame, ReadResponse):
        kind, direction = "read_response", "bus"
        fields = {"start": frame.start, "count": len(frame.values)}
        if frame.start is not None:
            fields.update(frame.decoded())
        fields["raw"] = {"values": list(frame.values)}
    elif isinstance(frame, ExceptionResponse):
        kind, direction = "exception", "bus"
        fields = {"function": frame.function, "exception_code": frame.code}
        fields["raw"] = {"function": frame.function, "code": frame.code}
    else:
        kind, direction = ("write_request", "host") if isinstance(frame, WriteRequest) else ("write_response", "bus")
        fields = {"register": frame.register, "register_name": register_name(frame.register), "value": frame.value}
        fields["raw"] = {"register": frame.register, "value": frame.value}
    return record_of_frame(offset, raw, direction, kind, raw[1], {"address": frame.address}, fields)


class ModbusDissector:
    """Modbus-RTU: ``direction`` as :class:`ModbusParser` (None = both directions interleaved on the wire)."""

    def __init__(self, direction: Direction = None) -> None:
        self._parser = ModbusParser(direction)
        self.direction = direction

    @property
    def counters(self) -> ParserCounters:
        return self._parser.counters

    def feed(self, data: bytes | bytearray | memoryview) -> list[Record]:
        return [self._record(e) for e in self._parser.feed_events(data)]

    def flush(self) -> list[Record]:
        return [self._record(e) for e in self._parser.flush()]

    def _record(self, event: object) -> Record:
        if isinstance(event, Located):
            return modbus_record(event.offset, event.frame, event.raw)
        return _event_record(event, self.direction)
