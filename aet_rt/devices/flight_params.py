"""Parameter values on the MAVLink wire: MAV_PARAM_TYPE, the two integer encodings, and exact-bit frames.

PARAM_VALUE/PARAM_SET carry every value in a float field. PX4 puts an integer's bytes in it unchanged
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot converts the number (PARAM_ENCODE_C_CAST). Bytewise
integers can look like signalling NaNs, which a float round trip through Python would quiet, so values are read
from the frame's raw payload and written with the payload built from the raw bits.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass
from typing import Any

from protocols.mavlink import message_class

PARAM_ID_LEN = 16


class ParamType(enum.IntEnum):
    """MAV_PARAM_TYPE."""

    UINT8 = 1
    INT8 = 2
    UINT16 = 3
    INT16 = 4
    UINT32 = 5
    INT32 = 6
    UINT64 = 7
    INT64 = 8
    REAL32 = 9
    REAL64 = 10


_INT_FORMATS = {
    ParamType.UINT8: "<B", ParamType.INT8: "<b", ParamType.UINT16: "<H", ParamType.INT16: "<h",
    ParamType.UINT32: "<I", ParamType.INT32: "<i",
}


class ParamEncoding(enum.Enum):
    BYTEWISE = "bytewise"  # PX4
    C_CAST = "c_cast"  # ArduPilot


class ParamValueError(ValueError):
    """A value cannot be carried as the given parameter type."""

    def __init__(self, name: str, value: object, reason: str) -> None:
        self.name = name
        self.value = value
        self.reason = reason
        super().__init__(f"parameter {name}: {value!r}: {reason}")


@dataclass(frozen=True, slots=True)
class Param:
    """One parameter as the board reported it; ``value`` is int for integer types."""

    name: str
    value: int | float
    type: ParamType | int
    index: int
    count: int


def _int_format(ptype: int) -> str | None:
    return _INT_FORMATS.get(ParamType(ptype)) if ptype in ParamType._value2member_map_ else None


def encode_bits(name: str, value: float, ptype: int, encoding: ParamEncoding) -> bytes:
    """The 4 bytes of the float field that carry ``value`` of type ``ptype``."""
    if ptype == ParamType.REAL32:
        return struct.pack("<f", float(value))
    fmt = _int_format(ptype)
    if fmt is None:
        raise ParamValueError(name, value, f"type {ptype} does not fit the 4-byte float field")
    if not float(value).is_integer():
        raise ParamValueError(name, value, f"{ParamType(ptype).name} needs an integer")
    number = int(value)
    try:
        packed = struct.pack(fmt, number)
    except struct.error:
        raise ParamValueError(name, value, f"out of range for {ParamType(ptype).name}") from None
    if encoding is ParamEncoding.BYTEWISE:
        return packed.ljust(4, b"\x00")
    return struct.pack("<f", float(number))


def decode_bits(raw: bytes, ptype: int, encoding: ParamEncoding) -> int | float:
    """Inverse of :func:`encode_bits`."""
    fmt = _int_format(ptype)
    if fmt is None:
        return float(struct.unpack("<f", raw)[0])
    if encoding is ParamEncoding.BYTEWISE:
        return int(struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0])
    value = float(struct.unpack("<f", raw)[0])
    return int(value) if math.isfinite(value) else 0


def param_id(name: str) -> bytes:
    raw = name.encode("ascii")
    if not raw or len(raw) > PARAM_ID_LEN:
        raise ParamValueError(name, name, f"a parameter id is 1..{PARAM_ID_LEN} ASCII characters")
    return raw


def value_bits(msg: Any) -> bytes:
    """The raw float field of a PARAM_VALUE or PARAM_SET (first in the payload; MAVLink 2 may truncate it)."""
    buf = bytes(msg.get_msgbuf())
    header = 10 if buf[0] == 0xFD else 6
    length = buf[1]
    payload = buf[header : header + length].ljust(4, b"\x00")
    return payload[:4]


def decode_param(msg: Any, encoding: ParamEncoding) -> Param:
    """A PARAM_VALUE as a :class:`Param`."""
    ptype = int(msg.param_type)
    typed: ParamType | int = ParamType(ptype) if ptype in ParamType._value2member_map_ else ptype
    return Param(str(msg.param_id), decode_bits(value_bits(msg), ptype, encoding), typed,
                 int(msg.param_index), int(msg.param_count))


_PARAM_SET = message_class("PARAM_SET")
_PARAM_VALUE = message_class("PARAM_VALUE")


class _ExactParamSet(_PARAM_SET):  # type: ignore[misc,valid-type]
    """PARAM_SET whose float field is packed from given bits."""

    def __init__(self, bits: bytes, *args: Any) -> None:
        super().__init__(*args)
        self._bits = bits

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        tail = struct.pack("<BB16sB", self.target_system, self.target_component, self._param_id_raw, self.param_type)
        return bytes(self._pack(mav, self.crc_extra, self._bits + tail, force_mavlink1=force_mavlink1))


class _ExactParamValue(_PARAM_VALUE):  # type: ignore[misc,valid-type]
    """PARAM_VALUE whose float field is packed from given bits (for emulators)."""

    def __init__(self, bits: bytes, *args: Any) -> None:
        super().__init__(*args)
        self._bits = bits

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        tail = struct.pack("<HH16sB", self.param_count, self.param_index, self._param_id_raw, self.param_type)
        return bytes(self._pack(mav, self.crc_extra, self._bits + tail, force_mavlink1=force_mavlink1))


def param_set_message(target: tuple[int, int], name: str, value: float, ptype: int, encoding: ParamEncoding) -> Any:
    bits = encode_bits(name, value, ptype, encoding)
    return _ExactParamSet(bits, target[0], target[1], param_id(name), struct.unpack("<f", bits)[0], ptype)


def param_value_message(name: str, value: float, ptype: int, index: int, count: int, encoding: ParamEncoding) -> Any:
    bits = encode_bits(name, value, ptype, encoding)
    return _ExactParamValue(bits, param_id(name), struct.unpack("<f", bits)[0], ptype, count, index)
