"""The WitMotion register file (REG.h of the official SDK), shared by stream commands and Modbus-RTU.

Registers are 16-bit; the data registers hold signed values. The map below gives the data registers the
runtime reads (their names and scalings); ``decode_registers`` turns a block read from a known start register
into engineering values.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from protocols.errors import DecodeError

REGISTER_COUNT = 0x90  # REGSIZE: addresses 0x00..0x8F


class Register(IntEnum):
    """Register addresses (names as in the SDK's REG.h)."""

    SAVE = 0x00
    CALSW = 0x01
    RSW = 0x02
    RRATE = 0x03
    BAUD = 0x04
    AXOFFSET = 0x05
    AYOFFSET = 0x06
    AZOFFSET = 0x07
    GXOFFSET = 0x08
    GYOFFSET = 0x09
    GZOFFSET = 0x0A
    HXOFFSET = 0x0B
    HYOFFSET = 0x0C
    HZOFFSET = 0x0D
    IICADDR = 0x1A
    LEDOFF = 0x1B
    BANDWIDTH = 0x1F
    GYRORANGE = 0x20
    ACCRANGE = 0x21
    SLEEP = 0x22
    ORIENT = 0x23
    AXIS6 = 0x24
    FILTK = 0x25
    GPSBAUD = 0x26
    READADDR = 0x27
    VERSION = 0x2E
    YYMM = 0x30
    DDHH = 0x31
    MMSS = 0x32
    MS = 0x33
    AX = 0x34
    AY = 0x35
    AZ = 0x36
    GX = 0x37
    GY = 0x38
    GZ = 0x39
    HX = 0x3A
    HY = 0x3B
    HZ = 0x3C
    ROLL = 0x3D
    PITCH = 0x3E
    YAW = 0x3F
    TEMP = 0x40
    Q0 = 0x51
    Q1 = 0x52
    Q2 = 0x53
    Q3 = 0x54
    KEY = 0x69


@dataclass(frozen=True, slots=True)
class RegisterSpec:
    """One data register: its name in decoded output, engineering value = raw × scale, in ``unit``."""

    name: str
    scale: float
    unit: str
    signed: bool = True


_ACC = 16.0 / 32768.0
_GYRO = 2000.0 / 32768.0
_ANGLE = 180.0 / 32768.0
_Q = 1.0 / 32768.0

REGISTER_MAP: dict[int, RegisterSpec] = {
    Register.AX: RegisterSpec("acc_x", _ACC, "g"),
    Register.AY: RegisterSpec("acc_y", _ACC, "g"),
    Register.AZ: RegisterSpec("acc_z", _ACC, "g"),
    Register.GX: RegisterSpec("gyro_x", _GYRO, "deg/s"),
    Register.GY: RegisterSpec("gyro_y", _GYRO, "deg/s"),
    Register.GZ: RegisterSpec("gyro_z", _GYRO, "deg/s"),
    Register.HX: RegisterSpec("mag_x", 1.0, "lsb"),
    Register.HY: RegisterSpec("mag_y", 1.0, "lsb"),
    Register.HZ: RegisterSpec("mag_z", 1.0, "lsb"),
    Register.ROLL: RegisterSpec("roll", _ANGLE, "deg"),
    Register.PITCH: RegisterSpec("pitch", _ANGLE, "deg"),
    Register.YAW: RegisterSpec("yaw", _ANGLE, "deg"),
    Register.TEMP: RegisterSpec("temperature", 0.01, "degC"),
    Register.Q0: RegisterSpec("q_w", _Q, "1"),
    Register.Q1: RegisterSpec("q_x", _Q, "1"),
    Register.Q2: RegisterSpec("q_y", _Q, "1"),
    Register.Q3: RegisterSpec("q_z", _Q, "1"),
    Register.VERSION: RegisterSpec("version", 1.0, "1", signed=False),
}
_SIGNED_CONFIG = {
    Register.AXOFFSET,
    Register.AYOFFSET,
    Register.AZOFFSET,
    Register.GXOFFSET,
    Register.GYOFFSET,
    Register.GZOFFSET,
    Register.HXOFFSET,
    Register.HYOFFSET,
    Register.HZOFFSET,
}
# configuration registers: codes and raw offsets, decoded as plain integers under their lower-case names
REGISTER_MAP.update(
    {
        reg: RegisterSpec(reg.name.lower(), 1.0, "1", signed=reg in _SIGNED_CONFIG)
        for reg in Register
        if reg < Register.YYMM or reg == Register.KEY
    }
)


def register_name(address: int) -> str:
    try:
        return Register(address).name
    except ValueError:
        return f"REG_0x{address:02X}"


def to_int16(value: int) -> int:
    value &= 0xFFFF
    return value - 0x10000 if value & 0x8000 else value


def decode_registers(start: int, values: tuple[int, ...] | list[int]) -> dict[str, float]:
    """Engineering values of a block of registers read from ``start`` (unmapped registers are left out).

    Keys are the map's name with a unit suffix: ``acc_x_g``, ``gyro_z_dps``, ``mag_x_lsb``, ``roll_deg``,
    ``temperature_c``, ``q_w`` (dimensionless, no suffix).
    """
    if not 0 <= start < REGISTER_COUNT or start + len(values) > REGISTER_COUNT:
        raise DecodeError(f"registers 0x{start:02X}+{len(values)} run past the register file (0x00-0x8F)")
    out: dict[str, float] = {}
    for k, raw in enumerate(values):
        spec = REGISTER_MAP.get(start + k)
        if spec is not None:
            value = to_int16(raw) if spec.signed else raw & 0xFFFF
            suffix = _UNIT_SUFFIX[spec.unit]
            out[f"{spec.name}_{suffix}" if suffix else spec.name] = value * spec.scale
    return out


_UNIT_SUFFIX = {"g": "g", "deg/s": "dps", "lsb": "lsb", "deg": "deg", "degC": "c", "1": ""}
