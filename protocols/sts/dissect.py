"""Capture dissector behind ``aet-decode``: STS bytes → JSON-ready records.

``StsDissector("host")`` decodes instruction packets, ``StsDissector("bus")`` status packets, ``StsDissector(None)`` a
mixed one-wire capture (the host's frames and the servos' replies interleaved, with or without the host's
echo). In a mixed capture each instruction sets up the replies it expects, so READ / SYNC_READ reply data is
named by register with units. A frame that is valid either way (an echoed READ is also a valid status packet)
is classified by context: byte-identical to the instruction just before it → that instruction's echo; matching
an expected reply (ID and data length) → status; a plausible instruction → instruction; else status.
A retried instruction identical to the previous one is therefore reported as an echo, and so is a reply that
happens to equal its request (PING → ERR 0x01 ack): the bytes cannot tell. For a capture known to hold each host
frame once (a sniffer on the wire, or the host's RX without its TX), pass ``echo=False``.

Records follow :mod:`protocols.dissection`: frames have ``type`` = instruction name (``code`` its byte) or
``STATUS`` (``code`` None), ``direction`` host / bus, header ``id`` (and ``echo`` on a host frame heard back), and
``fields`` with registers as ``{"value": SI, "unit": ..., "raw": register units}``; a status packet's ERR byte
is ``fields.servo_error`` (flag names) and ``fields.servo_error_raw``. ``checksum_error`` / ``oversize`` /
``truncated`` describe failed candidates, whose bytes then also appear in a ``skipped`` record (bytes dropped).
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass
from typing import Any, Literal

from protocols.dissection import frame_record, stream_error_record
from protocols.stream import ChecksumMismatch, Located, Oversize, Skipped, StreamEvent, Truncated
from protocols.sts.packets import (
    BROADCAST_ID,
    INSTRUCTION_BY_CODE,
    MAX_ID,
    SERVO_ERROR_BY_CODE,
    Instruction,
    InstructionPacket,
    ServoError,
    StatusPacket,
)
from protocols.sts.parser import BusParser, HostParser, RawParser
from protocols.sts.table import DEFAULT_SPEED_UNIT, RAD_PER_STEP, SI_SYMBOL, decode_raw, registers_in, to_si

Direction = Literal["host", "bus"] | None
Record = dict[str, Any]

_NO_PARAMS = frozenset(
    {
        Instruction.PING,
        Instruction.ACTION,
        Instruction.RECOVERY,
        Instruction.RESTART,
        Instruction.BACKUP,
        Instruction.RESET_TURNS,
    }
)


@dataclass(frozen=True, slots=True)
class _Expected:
    """A reply the last instruction asked for; ``servo_id`` None for a broadcast PING (any one servo)."""

    servo_id: int | None
    request: str
    address: int | None
    length: int
    optional: bool  # write acknowledgements exist only with status return level 1


def _plausible(packet: InstructionPacket) -> bool:
    """Whether the parameters have the shape the instruction needs."""
    instruction, n = packet.instruction, len(packet.params)
    if instruction in _NO_PARAMS:
        return n == 0
    if instruction is Instruction.READ:
        return n == 2
    if instruction in (Instruction.WRITE, Instruction.REG_WRITE):
        return n >= 2
    if instruction is Instruction.OFFSET_CAL:
        return n in (0, 2)
    if packet.servo_id != BROADCAST_ID or n < 3:
        return False
    if instruction is Instruction.SYNC_READ:
        return packet.params[1] > 0
    length = packet.params[1]
    return length > 0 and (n - 2) % (length + 1) == 0


def _hex(data: bytes) -> str:
    return data.hex(" ")


class StsDissector:
    """Stateful decoder of one capture; ``feed`` chunks in order, then ``flush``."""

    def __init__(self, direction: Direction = None, speed_unit: float = DEFAULT_SPEED_UNIT, echo: bool = True) -> None:
        """``speed_unit``: steps/s per LSB of the speed registers; ``echo``: a mixed capture may repeat host frames."""
        if direction not in ("host", "bus", None):
            raise ValueError(f"direction must be 'host', 'bus' or None, not {direction!r}")
        self.direction = direction
        self.speed_unit = speed_unit
        self.echo = echo
        self._parser: HostParser | BusParser | RawParser = (
            HostParser() if direction == "host" else BusParser() if direction == "bus" else RawParser()
        )
        self._pending: deque[_Expected] = deque()
        self._last_instruction: bytes | None = None
        self._by_type: Counter[str] = Counter()
        self._echoes = 0
        self._missing = 0
        self._unsolicited = 0

    def feed(self, data: bytes | bytearray | memoryview) -> list[Record]:
        return [self._record(event) for event in self._parser.feed_events(data)]

    def flush(self) -> list[Record]:
        records = [self._record(event) for event in self._parser.flush()]
        self._drop_pending()
        return records

    @property
    def by_type(self) -> dict[str, int]:
        """Number of records of each type."""
        return dict(self._by_type)

    @property
    def counters(self) -> dict[str, int]:
        """Parser counters plus what the pairing found, for ``--summary``."""
        out = self._parser.counters.as_dict()
        out["echoes"] += self._echoes
        out["instructions"] = sum(n for t, n in self._by_type.items() if t in Instruction.__members__) - self._echoes
        out["statuses"] = self._by_type.get("STATUS", 0)
        out["missing_replies"] = self._missing
        out["unsolicited_replies"] = self._unsolicited
        return out

    # -- events -> records -------------------------------------------------------------------------------------

    def _record(self, event: StreamEvent[Any]) -> Record:
        record = self._frame_record(event) if isinstance(event, Located) else self._error_record(event)
        self._by_type[record["type"]] += 1
        return record

    def _error_record(self, event: Skipped | ChecksumMismatch | Oversize | Truncated) -> Record:
        return stream_error_record(event, self.direction)

    def _frame_record(self, located: Located[Any]) -> Record:
        frame = located.frame
        if isinstance(frame, InstructionPacket):
            return self._instruction_record(located.offset, frame, located.raw, echo=False)
        if isinstance(frame, StatusPacket):
            return self._status_record(located.offset, frame, located.raw, None)
        return self._mixed_record(located.offset, located.raw)

    def _mixed_record(self, offset: int, raw: bytes) -> Record:
        servo_id, code, body = raw[2], raw[4], raw[5:-1]
        if self.echo and raw == self._last_instruction:
            self._last_instruction = None
            self._echoes += 1
            instruction = INSTRUCTION_BY_CODE[code]
            assert instruction is not None
            return self._instruction_record(offset, InstructionPacket(servo_id, instruction, body), raw, echo=True)
        instruction = INSTRUCTION_BY_CODE[code]
        status_ok = servo_id <= MAX_ID and code <= 0x7F
        packet = InstructionPacket(servo_id, instruction, body) if instruction is not None else None
        if packet is not None and (
            servo_id == BROADCAST_ID or not status_ok or (not self._expects(servo_id, len(body)) and _plausible(packet))
        ):
            self._last_instruction = raw
            self._expect_replies(packet)
            return self._instruction_record(offset, packet, raw, echo=False)
        self._last_instruction = None
        status = StatusPacket(servo_id, SERVO_ERROR_BY_CODE[code], body)
        return self._status_record(offset, status, raw, self._match(status))

    # -- pairing -----------------------------------------------------------------------------------------------

    def _expects(self, servo_id: int, n_data: int) -> bool:
        return any(e.servo_id in (None, servo_id) and e.length == n_data for e in self._pending)

    def _drop_pending(self) -> None:
        self._missing += sum(1 for e in self._pending if not e.optional)
        self._pending.clear()

    def _expect_replies(self, packet: InstructionPacket) -> None:
        self._drop_pending()
        instruction, servo_id, params = packet.instruction, packet.servo_id, packet.params
        if instruction is Instruction.SYNC_READ and len(params) >= 3:
            self._pending.extend(_Expected(i, "SYNC_READ", params[0], params[1], False) for i in params[2:])
        elif instruction is Instruction.PING:
            self._pending.append(_Expected(None if servo_id == BROADCAST_ID else servo_id, "PING", None, 0, False))
        elif servo_id == BROADCAST_ID:
            return
        elif instruction is Instruction.READ and len(params) == 2:
            self._pending.append(_Expected(servo_id, "READ", params[0], params[1], False))
        elif instruction is not Instruction.RESTART:
            self._pending.append(_Expected(servo_id, instruction.name, None, 0, True))

    def _match(self, status: StatusPacket) -> _Expected | None:
        """Pair a reply with the first pending request from its servo; earlier requests go unanswered."""
        for index, expected in enumerate(self._pending):
            if expected.servo_id in (None, status.servo_id):
                for _ in range(index):
                    if not self._pending.popleft().optional:
                        self._missing += 1
                return self._pending.popleft()
        self._unsolicited += 1
        return None

    # -- field decoding ----------------------------------------------------------------------------------------

    def _registers(self, address: int, data: bytes) -> dict[str, Record]:
        out: dict[str, Record] = {}
        for reg in registers_in(address, len(data)):
            raw = decode_raw(reg, data[reg.address - address :])
            out[reg.name] = {"value": to_si(reg, raw, self.speed_unit), "unit": SI_SYMBOL[reg.unit], "raw": raw}
        return out

    def _instruction_record(self, offset: int, packet: InstructionPacket, raw: bytes, echo: bool) -> Record:
        header: Record = {"id": packet.servo_id, "echo": True} if echo else {"id": packet.servo_id}
        instruction = packet.instruction
        fields = self._instruction_fields(packet)
        return frame_record(offset, raw, "host", instruction.name, int(instruction), header, fields)

    def _instruction_fields(self, packet: InstructionPacket) -> Record:
        instruction, params = packet.instruction, packet.params
        if not _plausible(packet):
            return {"malformed": True, "params": _hex(params)}
        if instruction in (Instruction.READ, Instruction.SYNC_READ):
            address, length = params[0], params[1]
            names = [r.name for r in registers_in(address, length)]
            fields: Record = {"address": address, "length": length, "registers": names}
            if instruction is Instruction.SYNC_READ:
                fields["ids"] = list(params[2:])
            return fields
        if instruction in (Instruction.WRITE, Instruction.REG_WRITE):
            address, data = params[0], params[1:]
            return {"address": address, "data": _hex(data), "registers": self._registers(address, data)}
        if instruction is Instruction.SYNC_WRITE:
            address, length = params[0], params[1]
            servos = [
                {"id": params[i], "data": _hex(chunk), "registers": self._registers(address, chunk)}
                for i in range(2, len(params), length + 1)
                for chunk in (params[i + 1 : i + 1 + length],)
            ]
            return {"address": address, "length": length, "servos": servos}
        if instruction is Instruction.OFFSET_CAL and params:
            steps = int.from_bytes(params, "little")
            return {"position": {"value": steps * RAD_PER_STEP, "unit": "rad", "raw": steps}}
        return {}

    def _status_record(self, offset: int, packet: StatusPacket, raw: bytes, request: _Expected | None) -> Record:
        error = ServoError(packet.error)
        fields: Record = {
            "servo_error": [flag.name for flag in ServoError if flag and flag in error],
            "servo_error_raw": int(error),
            "data": _hex(packet.data),
        }
        if request is not None:
            fields["request"] = request.request
            if request.address is not None:
                fields["address"] = request.address
                fields["registers"] = self._registers(request.address, packet.data)
        return frame_record(offset, raw, "bus", "STATUS", None, {"id": packet.servo_id}, fields)
