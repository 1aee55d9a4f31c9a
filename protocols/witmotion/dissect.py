"""JSON-ready records of WitMotion traffic, for the capture decoder ``aet-decode``.

Every record has ``offset`` (absolute stream offset of its first byte), ``type`` and ``bytes`` (hex of the
wire bytes); decoded frames add their engineering fields and ``raw`` (the integers as sent); checksum errors,
skipped garbage and a truncated tail are records of their own.
"""

from __future__ import annotations

from typing import Any, Literal

from protocols.stream import ChecksumMismatch, Located, ParserCounters, Skipped, Truncated
from protocols.witmotion.commands import (
    UNLOCK_KEY,
    BaudRate,
    Calibration,
    Command,
    CommandParser,
    Orientation,
    OutputRate,
)
from protocols.witmotion.frames import FrameType, UnknownFrame, WitFrame, frame_type_of
from protocols.witmotion.modbus import ExceptionResponse, ModbusFrame, ReadRequest, ReadResponse, WriteRequest
from protocols.witmotion.modbus_parser import Direction, ModbusParser
from protocols.witmotion.parser import WitParser
from protocols.witmotion.registers import Register, register_name

Record = dict[str, Any]


def _event_record(event: object) -> Record:
    if isinstance(event, ChecksumMismatch):
        return {
            "offset": event.offset,
            "type": "checksum_error",
            "bytes": event.raw.hex(" "),
            "expected": event.expected,
            "received": event.received,
        }
    if isinstance(event, Skipped):
        return {"offset": event.offset, "type": "skipped", "length": len(event.raw), "bytes": event.raw.hex(" ")}
    if isinstance(event, Truncated):
        return {"offset": event.offset, "type": "truncated", "length": len(event.raw), "bytes": event.raw.hex(" ")}
    raise TypeError(f"not a stream event: {event!r}")


def frame_record(offset: int, frame: WitFrame, raw: bytes) -> Record:
    kind = frame_type_of(frame)
    name = "unknown" if isinstance(frame, UnknownFrame) else FrameType(kind).name.lower()
    record: Record = {"offset": offset, "type": name, "frame_type": kind, "bytes": raw.hex(" ")}
    record.update(frame.units())
    record["raw"] = dict(zip(frame.RAW_NAMES, frame.raw, strict=True))
    return record


def _command_meaning(command: Command) -> str | list[str] | None:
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


def command_record(offset: int, command: Command, raw: bytes) -> Record:
    record: Record = {
        "offset": offset,
        "type": "command",
        "bytes": raw.hex(" "),
        "register": command.register,
        "register_name": command.name,
        "value": command.value,
    }
    meaning = _command_meaning(command)
    if meaning is not None:
        record["meaning"] = meaning
    record["raw"] = {"register": command.register, "dl": command.value & 0xFF, "dh": command.value >> 8}
    return record


class Dissector:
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
            if isinstance(event.frame, Command):
                return command_record(event.offset, event.frame, event.raw)
            return frame_record(event.offset, event.frame, event.raw)
        return _event_record(event)


def modbus_record(offset: int, frame: ModbusFrame, raw: bytes) -> Record:
    record: Record = {"offset": offset, "type": "", "bytes": raw.hex(" "), "address": frame.address}
    if isinstance(frame, ReadRequest):
        record.update(type="read_request", start=frame.start, start_name=register_name(frame.start), count=frame.count)
        record["raw"] = {"start": frame.start, "count": frame.count}
    elif isinstance(frame, ReadResponse):
        record.update(type="read_response", start=frame.start, count=len(frame.values))
        if frame.start is not None:
            record.update(frame.decoded())
        record["raw"] = {"values": list(frame.values)}
    elif isinstance(frame, ExceptionResponse):
        record.update(type="exception", function=frame.function, code=frame.code)
        record["raw"] = {"function": frame.function, "code": frame.code}
    else:
        kind = "write_request" if isinstance(frame, WriteRequest) else "write_response"
        record.update(type=kind, register=frame.register, register_name=register_name(frame.register))
        record["value"] = frame.value
        record["raw"] = {"register": frame.register, "value": frame.value}
    return record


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
        return _event_record(event)
