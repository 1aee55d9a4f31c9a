"""STS packets: instruction and status frames, checksum, and one encoder per instruction.

Instruction ``FF FF ID LEN INST P1..PN CHK`` and status ``FF FF ID LEN ERR D1..DN CHK``, LEN = N + 2,
CHK = ~(ID + LEN + INST/ERR + ΣP) & 0xFF. Encoders validate every argument and raise :class:`EncodeError`
naming it; they never build a frame the bus could not carry.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum, IntFlag

from protocols.errors import DecodeError, EncodeError

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_ID = 0xFD
"""Highest unicast ID (253)."""
MAX_LEN = 0xFF
"""LEN is one byte."""
MAX_STATUS_LEN = 250
"""Longest status LEN accepted: Feetech's SDK (``scservo_sdk``, ``RXPACKET_MAX_LEN``) drops a reply whose LEN is
larger, so no servo answer longer than this is ever read. The memory table ends at 87, but a READ may ask for any
length; a false header's LEN is still bounded (a resync waits for at most 254 bytes)."""
MAX_STATUS_DATA = MAX_STATUS_LEN - 2
"""Longest status data (248 bytes), and the longest READ / SYNC_READ length the encoders build."""


class Instruction(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    RECOVERY = 0x06
    RESTART = 0x08
    BACKUP = 0x09
    RESET_TURNS = 0x0A
    OFFSET_CAL = 0x0B
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83


class ServoError(IntFlag):
    """Status packet ERR bits (undocumented bits are kept as they come)."""

    NONE = 0
    VOLTAGE = 0x01
    ANGLE = 0x02
    OVERHEAT = 0x04
    OVERCURRENT = 0x08
    OVERLOAD = 0x20


INSTRUCTION_BY_CODE: tuple[Instruction | None, ...] = tuple(
    Instruction(c) if c in Instruction._value2member_map_ else None for c in range(256)
)
"""Code → Instruction, None for codes that are not instructions (table lookup for the parser's hot loop)."""
SERVO_ERROR_BY_CODE: tuple[ServoError, ...] = tuple(ServoError(c) for c in range(256))


@dataclass(frozen=True, slots=True)
class InstructionPacket:
    servo_id: int
    instruction: Instruction
    params: bytes


@dataclass(frozen=True, slots=True)
class StatusPacket:
    servo_id: int
    error: ServoError
    data: bytes


def checksum(body: bytes) -> int:
    """Checksum over ID, LEN, INST/ERR and parameters (the two FF are not summed)."""
    return ~sum(body) & 0xFF


def _frame(servo_id: int, code: int, payload: bytes) -> bytes:
    body = bytes((servo_id, len(payload) + 2, code)) + payload
    return HEADER + body + bytes((checksum(body),))


def _check_int(argument: str, value: object, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise EncodeError(argument, value, "must be an int")
    if not lo <= value <= hi:
        raise EncodeError(argument, value, f"must be in {lo}..{hi}")
    return value


def _check_id(value: object, broadcast: bool, argument: str = "servo_id") -> int:
    servo_id = _check_int(argument, value, 0, 0xFF)
    if servo_id == 0xFF:
        raise EncodeError(argument, value, "255 is not an ID")
    if servo_id == BROADCAST_ID and not broadcast:
        raise EncodeError(argument, value, "broadcast (254) not allowed here")
    return servo_id


def _check_payload(argument: str, payload: bytes) -> bytes:
    if len(payload) + 2 > MAX_LEN:
        raise EncodeError(argument, len(payload), f"payload too long: LEN {len(payload) + 2} > {MAX_LEN}")
    return payload


def encode_instruction(packet: InstructionPacket) -> bytes:
    """Any instruction packet → bytes (only the envelope is checked)."""
    servo_id = _check_id(packet.servo_id, broadcast=True)
    code = _check_int("instruction", int(packet.instruction), 0, 0xFF)
    if INSTRUCTION_BY_CODE[code] is None:
        raise EncodeError("instruction", packet.instruction, "not an STS instruction")
    return _frame(servo_id, code, _check_payload("params", bytes(packet.params)))


def encode_status(packet: StatusPacket) -> bytes:
    """A status packet → bytes, as a servo (or the emulator) sends it."""
    servo_id = _check_id(packet.servo_id, broadcast=False)
    error = _check_int("error", int(packet.error), 0, 0x7F)
    data = bytes(packet.data)
    if len(data) > MAX_STATUS_DATA:
        raise EncodeError("data", len(data), f"status data longer than {MAX_STATUS_DATA}")
    return _frame(servo_id, error, data)


def ping(servo_id: int) -> bytes:
    """PING (broadcast allowed: answered, so only with one servo on the bus)."""
    return _frame(_check_id(servo_id, broadcast=True), Instruction.PING, b"")


def read(servo_id: int, address: int, length: int) -> bytes:
    _check_id(servo_id, broadcast=False)
    _check_int("address", address, 0, 0xFF)
    _check_int("length", length, 1, MAX_STATUS_DATA)
    return _frame(servo_id, Instruction.READ, bytes((address, length)))


def _write(instruction: Instruction, servo_id: int, address: int, data: bytes) -> bytes:
    _check_id(servo_id, broadcast=True)
    _check_int("address", address, 0, 0xFF)
    data = bytes(data)
    if not data:
        raise EncodeError("data", data, "nothing to write")
    return _frame(servo_id, instruction, _check_payload("data", bytes((address,)) + data))


def write(servo_id: int, address: int, data: bytes) -> bytes:
    return _write(Instruction.WRITE, servo_id, address, data)


def reg_write(servo_id: int, address: int, data: bytes) -> bytes:
    """REG_WRITE: buffered until ACTION."""
    return _write(Instruction.REG_WRITE, servo_id, address, data)


def action(servo_id: int = BROADCAST_ID) -> bytes:
    return _frame(_check_id(servo_id, broadcast=True), Instruction.ACTION, b"")


def recovery(servo_id: int) -> bytes:
    """Factory reset. Refused for broadcast on purpose: every servo would come back as ID 1."""
    return _frame(_check_id(servo_id, broadcast=False), Instruction.RECOVERY, b"")


def restart(servo_id: int) -> bytes:
    """Restart (~1.8 s, no reply)."""
    return _frame(_check_id(servo_id, broadcast=True), Instruction.RESTART, b"")


def backup(servo_id: int) -> bytes:
    return _frame(_check_id(servo_id, broadcast=True), Instruction.BACKUP, b"")


def reset_turns(servo_id: int) -> bytes:
    return _frame(_check_id(servo_id, broadcast=True), Instruction.RESET_TURNS, b"")


def offset_cal(servo_id: int, position: int = 2048) -> bytes:
    """Position calibration (fw ≥ 3.10): the present position becomes ``position`` steps."""
    _check_id(servo_id, broadcast=True)
    _check_int("position", position, 0, 4095)
    return _frame(servo_id, Instruction.OFFSET_CAL, position.to_bytes(2, "little"))


def _check_ids(ids: Iterable[int], argument: str = "ids") -> list[int]:
    out = [_check_id(i, broadcast=False, argument=argument) for i in ids]
    if not out:
        raise EncodeError(argument, out, "no servo IDs")
    if len(set(out)) != len(out):
        raise EncodeError(argument, out, "duplicate servo IDs")
    return out


def sync_read(address: int, length: int, ids: Iterable[int]) -> bytes:
    """SYNC_READ: every listed servo replies with ``length`` bytes from ``address``, in list order."""
    _check_int("address", address, 0, 0xFF)
    _check_int("length", length, 1, MAX_STATUS_DATA)
    id_list = _check_ids(ids)
    payload = _check_payload("ids", bytes((address, length, *id_list)))
    return _frame(BROADCAST_ID, Instruction.SYNC_READ, payload)


def sync_write(address: int, length: int, data: Mapping[int, bytes]) -> bytes:
    """SYNC_WRITE: ``length`` bytes at ``address`` to each servo of ``data`` (id → bytes), no reply."""
    _check_int("address", address, 0, 0xFF)
    _check_int("length", length, 1, MAX_LEN)
    _check_ids(data.keys(), argument="data")
    payload = bytearray((address, length))
    for servo_id, chunk in data.items():
        chunk = bytes(chunk)
        if len(chunk) != length:
            raise EncodeError(f"data[{servo_id}]", chunk.hex(" "), f"{len(chunk)} bytes, sync write length is {length}")
        payload.append(servo_id)
        payload += chunk
    return _frame(BROADCAST_ID, Instruction.SYNC_WRITE, _check_payload("data", bytes(payload)))


class SyncWordWriter:
    """``sync_write(address, 2, {id: word.to_bytes(2, "little")})`` for a fixed list of IDs: the 500 Hz goal-speed
    write. The address and IDs are checked once, here; :meth:`frame` packs the words (one per ID, each
    0..0xFFFF, else :class:`EncodeError`) and the checksum, without the per-call dict, ID checks and bytearray of
    :func:`sync_write`."""

    __slots__ = ("_args", "_head", "_head_sum", "_pack")

    def __init__(self, address: int, ids: Iterable[int]) -> None:
        id_list = _check_ids(ids)  # a dict would hide a duplicate
        template = sync_write(address, 2, dict.fromkeys(id_list, b"\x00\x00"))  # every check sync_write makes
        self._head = template[:7]  # FF FF FE LEN 83 address 2
        self._head_sum = sum(template[2:7])
        self._args: list[int] = [v for servo_id in id_list for v in (servo_id, 0)]  # id, word, id, word, ...
        self._pack = struct.Struct("<" + "BH" * len(id_list)).pack

    def frame(self, words: Sequence[int]) -> bytes:
        """The SYNC_WRITE frame with ``words[k]`` for the k-th ID (little-endian, as the register holds it)."""
        args = self._args
        if len(words) != len(args) // 2:
            raise EncodeError("words", list(words), f"{len(words)} words for {len(args) // 2} servo ids")
        args[1::2] = words
        try:
            body = self._pack(*args)
        except struct.error:  # a word outside 0..0xFFFF, or not an int
            raise EncodeError("words", list(words), "each word must be an int in 0..0xFFFF") from None
        return self._head + body + bytes(((~(self._head_sum + sum(body))) & 0xFF,))


def _split_frame(frame: bytes) -> tuple[int, int, bytes]:
    frame = bytes(frame)
    if len(frame) < 6 or frame[:2] != HEADER:
        raise DecodeError(f"not an STS frame: {frame.hex(' ')}")
    length = frame[3]
    if length < 2 or len(frame) != length + 4:
        raise DecodeError(f"LEN {length} does not match a {len(frame)}-byte frame")
    expected = checksum(frame[2:-1])
    if frame[-1] != expected:
        raise DecodeError(f"checksum {frame[-1]:02X}, expected {expected:02X}")
    return frame[2], frame[4], frame[5:-1]


def decode_instruction(frame: bytes) -> InstructionPacket:
    """One complete instruction frame → packet (raises :class:`DecodeError`)."""
    servo_id, code, params = _split_frame(frame)
    instruction = INSTRUCTION_BY_CODE[code]
    if instruction is None:
        raise DecodeError(f"unknown instruction 0x{code:02X}")
    if servo_id == 0xFF:
        raise DecodeError("ID 255")
    return InstructionPacket(servo_id, instruction, params)


def decode_status(frame: bytes) -> StatusPacket:
    """One complete status frame → packet (raises :class:`DecodeError`)."""
    servo_id, error, data = _split_frame(frame)
    if servo_id > MAX_ID:
        raise DecodeError(f"status from ID {servo_id}")
    if error > 0x7F:
        raise DecodeError(f"ERR 0x{error:02X} has bit 7 set")
    return StatusPacket(servo_id, SERVO_ERROR_BY_CODE[error], data)
