"""Register-level encoders and decoders: registers by name, values in SI units.

``speed_unit`` (steps/s per LSB of the speed registers) follows the servo's phase bit 2; the default is
:data:`~protocols.sts.table.DEFAULT_SPEED_UNIT` (1 step/s, STS3032 as shipped).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping

from protocols.errors import EncodeError
from protocols.sts import packets
from protocols.sts.table import (
    DEFAULT_SPEED_UNIT,
    REGISTERS,
    ServoRegister,
    Value,
    decode_raw,
    encode_raw,
    from_si,
    register,
    to_si,
)


def _writable(name: str) -> ServoRegister:
    reg = register(name)
    if not reg.writable:
        raise EncodeError("register", name, "read-only register")
    return reg


def encode_value(name: str, value: Value, speed_unit: float = DEFAULT_SPEED_UNIT) -> bytes:
    """An SI value → the register's bytes (range checked)."""
    reg = register(name)
    return encode_raw(reg, from_si(reg, value, speed_unit))


def decode_value(name: str, data: bytes, speed_unit: float = DEFAULT_SPEED_UNIT) -> Value:
    """The register's bytes → SI value."""
    reg = register(name)
    if len(data) < reg.size:
        raise EncodeError("data", bytes(data).hex(" "), f"{name} needs {reg.size} bytes")
    return to_si(reg, decode_raw(reg, data), speed_unit)


def encode_block(values: Mapping[str, Value], speed_unit: float = DEFAULT_SPEED_UNIT) -> tuple[int, bytes]:
    """Contiguous writable registers → (start address, bytes). Gaps are refused: they would overwrite
    undocumented bytes with zeros."""
    if not values:
        raise EncodeError("values", {}, "no registers")
    regs = sorted((_writable(name) for name in values), key=lambda r: r.address)
    for prev, nxt in itertools.pairwise(regs):
        if prev.end != nxt.address:
            raise EncodeError("values", [r.name for r in regs], f"gap between {prev.name} and {nxt.name}")
    data = b"".join(encode_raw(r, from_si(r, values[r.name], speed_unit)) for r in regs)
    return regs[0].address, data


def register_span(first: str, last: str | None = None) -> tuple[int, int]:
    """(address, length) covering registers ``first`` .. ``last`` inclusive."""
    lo = register(first)
    hi = register(last) if last is not None else lo
    if hi.end <= lo.address:
        raise EncodeError("last", last, f"ends before {first} starts")
    return lo.address, hi.end - lo.address


def write_register(servo_id: int, name: str, value: Value, speed_unit: float = DEFAULT_SPEED_UNIT) -> bytes:
    """WRITE one register by name with an SI value."""
    reg = _writable(name)
    return packets.write(servo_id, reg.address, encode_raw(reg, from_si(reg, value, speed_unit)))


def reg_write_register(servo_id: int, name: str, value: Value, speed_unit: float = DEFAULT_SPEED_UNIT) -> bytes:
    """REG_WRITE one register (applied on ACTION)."""
    reg = _writable(name)
    return packets.reg_write(servo_id, reg.address, encode_raw(reg, from_si(reg, value, speed_unit)))


def write_registers(servo_id: int, values: Mapping[str, Value], speed_unit: float = DEFAULT_SPEED_UNIT) -> bytes:
    """WRITE several contiguous registers in one packet."""
    address, data = encode_block(values, speed_unit)
    return packets.write(servo_id, address, data)


def read_registers(servo_id: int, first: str, last: str | None = None) -> bytes:
    """READ registers ``first`` .. ``last`` (inclusive) of one servo."""
    address, length = register_span(first, last)
    return packets.read(servo_id, address, length)


def sync_read_registers(ids: Iterable[int], first: str, last: str | None = None) -> bytes:
    """SYNC_READ registers ``first`` .. ``last`` from each servo, replies in ``ids`` order."""
    address, length = register_span(first, last)
    return packets.sync_read(address, length, ids)


def sync_write_registers(name: str, values: Mapping[int, Value], speed_unit: float = DEFAULT_SPEED_UNIT) -> bytes:
    """SYNC_WRITE one register by name: ``values`` maps servo ID → SI value."""
    reg = _writable(name)
    data: dict[int, bytes] = {}
    for servo_id, value in values.items():
        data[servo_id] = encode_raw(reg, from_si(reg, value, speed_unit))
    return packets.sync_write(reg.address, reg.size, data)


def sync_write_block(values: Mapping[int, Mapping[str, Value]], speed_unit: float = DEFAULT_SPEED_UNIT) -> bytes:
    """SYNC_WRITE the same contiguous registers to several servos: servo ID → {name: SI value}."""
    blocks = {servo_id: encode_block(regs, speed_unit) for servo_id, regs in values.items()}
    if not blocks:
        raise EncodeError("values", {}, "no servos")
    spans = {(address, len(data)) for address, data in blocks.values()}
    if len(spans) != 1:
        raise EncodeError("values", sorted(spans), "every servo must write the same registers")
    ((address, length),) = spans
    return packets.sync_write(address, length, {i: data for i, (_, data) in blocks.items()})


def decode_registers_raw(address: int, data: bytes) -> dict[str, int]:
    """Reply data read from ``address`` → {register name: signed raw value} for every register fully inside."""
    end = address + len(data)
    out: dict[str, int] = {}
    for reg in REGISTERS:
        if reg.address >= address and reg.end <= end:
            offset = reg.address - address
            out[reg.name] = decode_raw(reg, data[offset : offset + reg.size])
    return out


def decode_registers(address: int, data: bytes, speed_unit: float = DEFAULT_SPEED_UNIT) -> dict[str, Value]:
    """Reply data read from ``address`` → {register name: SI value} for every register fully inside."""
    end = address + len(data)
    out: dict[str, Value] = {}
    for reg in REGISTERS:
        if reg.address >= address and reg.end <= end:
            offset = reg.address - address
            out[reg.name] = to_si(reg, decode_raw(reg, data[offset : offset + reg.size]), speed_unit)
    return out
