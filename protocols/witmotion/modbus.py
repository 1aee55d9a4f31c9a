"""Modbus-RTU register protocol of the RS485 WitMotion models (WT901C485, HWT905-485, …).

Frames: ``addr fn payload CRC`` with CRC-16/MODBUS sent low byte first; register addresses and values are
big-endian (the opposite of the stream protocol). Only what the IMUs implement: read holding registers (0x03),
write single register (0x06, answered by an identical echo) and exception responses (fn | 0x80).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from protocols.errors import DecodeError, EncodeError
from protocols.witmotion.registers import REGISTER_COUNT, decode_registers, to_int16

READ_HOLDING = 0x03
WRITE_SINGLE = 0x06
EXCEPTION_FLAG = 0x80
DEFAULT_ADDRESS = 0x50
MAX_READ_COUNT = 125  # byte count field is one byte: 2·125 = 250


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_modbus(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/MODBUS (reflected poly 0xA001, init 0xFFFF); append it little-endian."""
    crc = 0xFFFF
    table = _CRC_TABLE
    for b in data:
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc


def with_crc(body: bytes) -> bytes:
    return body + crc16_modbus(body).to_bytes(2, "little")


def _check_address(address: int) -> None:
    if not isinstance(address, int) or not 0x01 <= address <= 0xF7:
        raise EncodeError("address", address, "must be a Modbus slave address 0x01..0xF7")


def _check_register(argument: str, register: int) -> None:
    if not isinstance(register, int) or not 0 <= register < REGISTER_COUNT:
        raise EncodeError(argument, register, f"must be 0x00..0x{REGISTER_COUNT - 1:02X}")


@dataclass(frozen=True, slots=True)
class ReadRequest:
    """fn 0x03: read ``count`` registers from ``start``."""

    address: int
    start: int
    count: int

    def encode(self) -> bytes:
        _check_address(self.address)
        _check_register("start", self.start)
        if not 1 <= self.count <= MAX_READ_COUNT or self.start + self.count > REGISTER_COUNT:
            raise EncodeError("count", self.count, f"must be 1..{MAX_READ_COUNT} and stay inside the register file")
        return with_crc(struct.pack(">BBHH", self.address, READ_HOLDING, self.start, self.count))

    @property
    def response_size(self) -> int:
        return 5 + 2 * self.count


@dataclass(frozen=True, slots=True)
class ReadResponse:
    """Reply to a read: register values as signed int16; ``start`` is known only from the matching request."""

    address: int
    values: tuple[int, ...]
    start: int | None = None

    def encode(self) -> bytes:
        _check_address(self.address)
        if not 1 <= len(self.values) <= MAX_READ_COUNT:
            raise EncodeError("values", len(self.values), f"must hold 1..{MAX_READ_COUNT} registers")
        try:
            data = struct.pack(f">{len(self.values)}H", *(v & 0xFFFF for v in self.values))
        except struct.error as exc:  # non-int values
            raise EncodeError("values", self.values, str(exc)) from None
        return with_crc(bytes((self.address, READ_HOLDING, len(data))) + data)

    def decoded(self) -> dict[str, float]:
        """Engineering values (see :func:`decode_registers`); needs ``start``."""
        if self.start is None:
            raise DecodeError("the start register of this response is unknown (no matching request seen)")
        return decode_registers(self.start, self.values)


@dataclass(frozen=True, slots=True)
class WriteRequest:
    """fn 0x06: write one register; the IMU answers with the same 8 bytes."""

    address: int
    register: int
    value: int

    def encode(self) -> bytes:
        _check_address(self.address)
        _check_register("register", self.register)
        if not isinstance(self.value, int) or not -0x8000 <= self.value <= 0xFFFF:
            raise EncodeError("value", self.value, "must fit 16 bits")
        return with_crc(struct.pack(">BBHH", self.address, WRITE_SINGLE, self.register, self.value & 0xFFFF))


@dataclass(frozen=True, slots=True)
class WriteResponse:
    """The echo of a write request."""

    address: int
    register: int
    value: int

    def encode(self) -> bytes:
        return WriteRequest(self.address, self.register, self.value).encode()


@dataclass(frozen=True, slots=True)
class ExceptionResponse:
    """fn | 0x80 with an exception code (1 illegal function, 2 illegal address, 3 illegal value, …)."""

    address: int
    function: int
    code: int

    def encode(self) -> bytes:
        _check_address(self.address)
        return with_crc(bytes((self.address, (self.function | EXCEPTION_FLAG) & 0xFF, self.code & 0xFF)))


ModbusRequest = ReadRequest | WriteRequest
ModbusResponse = ReadResponse | WriteResponse | ExceptionResponse
ModbusFrame = ModbusRequest | ModbusResponse


def encode_unlock(address: int = DEFAULT_ADDRESS) -> bytes:
    return WriteRequest(address, 0x69, 0xB588).encode()


def encode_save(address: int = DEFAULT_ADDRESS) -> bytes:
    return WriteRequest(address, 0x00, 0x0000).encode()


def crc_ok(frame: bytes | bytearray | memoryview) -> bool:
    return len(frame) >= 4 and crc16_modbus(frame[:-2]) == (frame[-2] | frame[-1] << 8)


def decode_request(frame: bytes | bytearray) -> ModbusRequest:
    """One whole 8-byte request frame (CRC included)."""
    if len(frame) != 8 or not crc_ok(frame):
        raise DecodeError(f"not an 8-byte request with a good CRC: {bytes(frame).hex(' ')}")
    address, fn, reg, word = struct.unpack_from(">BBHH", frame)
    if fn == READ_HOLDING:
        return ReadRequest(address, reg, word)
    if fn == WRITE_SINGLE:
        return WriteRequest(address, reg, word)
    raise DecodeError(f"function 0x{fn:02X} is not a request these IMUs answer")


def decode_response(frame: bytes | bytearray, request: ModbusRequest | None = None) -> ModbusResponse:
    """One whole response frame; ``request`` (if given) supplies the start register of a read."""
    if len(frame) < 5 or not crc_ok(frame):
        raise DecodeError(f"not a response with a good CRC: {bytes(frame).hex(' ')}")
    address, fn = frame[0], frame[1]
    if fn & EXCEPTION_FLAG and len(frame) == 5:
        return ExceptionResponse(address, fn & 0x7F, frame[2])
    if fn == WRITE_SINGLE and len(frame) == 8:
        _, _, reg, word = struct.unpack_from(">BBHH", frame)
        return WriteResponse(address, reg, word)
    if fn == READ_HOLDING and len(frame) == 5 + frame[2] and frame[2] % 2 == 0:
        count = frame[2] // 2
        values = tuple(to_int16(v) for v in struct.unpack_from(f">{count}H", frame, 3))
        start = request.start if isinstance(request, ReadRequest) and request.count == count else None
        return ReadResponse(address, values, start)
    raise DecodeError(f"malformed response: {bytes(frame).hex(' ')}")
