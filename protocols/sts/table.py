"""The STS (STS3032) memory table as data, sign-magnitude coding and unit conversion.

Sources: docs/protocols.md#sts-bus and the Feetech memory table (ftservo-wiki ``parameter/memory-sts.md``). Two-byte
registers are little-endian. Values in SI (rad, rad/s, V, A, s, ratio 1.0 = 100 %); temperatures stay in °C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from protocols.errors import EncodeError

STEPS_PER_REV = 4096
RAD_PER_STEP = 2.0 * math.pi / STEPS_PER_REV

SPEED_UNIT_FINE = 1.0
"""Speed LSB in steps/s when phase (addr 18) bit 2 is set: 0.0146 rpm ≈ 1 step/s (STS3032 as shipped)."""
SPEED_UNIT_COARSE = 50.0
"""Speed LSB in steps/s when phase bit 2 is clear: 0.732 rpm ≈ 50 steps/s."""
DEFAULT_SPEED_UNIT = SPEED_UNIT_FINE
"""The speed unit every conversion assumes unless told otherwise; read phase bit 2 off the unit to be sure."""

BAUD_RATES: tuple[int, ...] = (1_000_000, 500_000, 250_000, 128_000, 115_200, 76_800, 57_600, 38_400)
"""Baud code (addr 6) → bit/s, from Feetech's memory table (LeRobot's table has codes 5–7 wrong)."""

Value = int | float


class Area(Enum):
    EEPROM = "eeprom"
    RAM = "ram"


class Access(Enum):
    RO = "ro"
    RW = "rw"


class Unit(Enum):
    """What one LSB of a register means; see :data:`SI_SYMBOL` for the SI unit of the converted value."""

    RAW = "raw"
    ANGLE = "angle"  # 1 step = 2π/4096 rad
    SPEED = "speed"  # speed_unit steps/s
    ACCELERATION = "acceleration"  # 100 steps/s²
    PERMILLE = "permille"  # 0.1 % of full scale
    PERCENT = "percent"  # 1 % of full scale
    DECIVOLT = "decivolt"  # 0.1 V
    CELSIUS = "celsius"  # 1 °C
    CURRENT = "current"  # 6.5 mA
    DELAY = "delay"  # 2 µs
    TIME_10MS = "time_10ms"  # 10 ms
    BAUD = "baud"  # code, see BAUD_RATES


SI_SYMBOL: dict[Unit, str] = {
    Unit.RAW: "",
    Unit.ANGLE: "rad",
    Unit.SPEED: "rad/s",
    Unit.ACCELERATION: "rad/s^2",
    Unit.PERMILLE: "ratio",
    Unit.PERCENT: "ratio",
    Unit.DECIVOLT: "V",
    Unit.CELSIUS: "degC",
    Unit.CURRENT: "A",
    Unit.DELAY: "s",
    Unit.TIME_10MS: "s",
    Unit.BAUD: "bit/s",
}

_SCALE: dict[Unit, float] = {
    Unit.ANGLE: RAD_PER_STEP,
    Unit.ACCELERATION: 100.0 * RAD_PER_STEP,
    Unit.PERMILLE: 1e-3,
    Unit.PERCENT: 1e-2,
    Unit.DECIVOLT: 0.1,
    Unit.CELSIUS: 1.0,
    Unit.CURRENT: 6.5e-3,
    Unit.DELAY: 2e-6,
    Unit.TIME_10MS: 1e-2,
}


@dataclass(frozen=True, slots=True)
class ServoRegister:
    """One entry of the memory table. ``raw_min``/``raw_max`` bound the signed value in register units."""

    name: str
    address: int
    size: int
    area: Area
    access: Access
    sign_bit: int | None
    unit: Unit
    raw_min: int
    raw_max: int

    @property
    def end(self) -> int:
        """First address after this register."""
        return self.address + self.size

    @property
    def writable(self) -> bool:
        return self.access is Access.RW


def _r(
    name: str, address: int, size: int, access: Access, unit: Unit, lo: int, hi: int, sign: int | None = None
) -> ServoRegister:
    # Factory parameters (80+) sit above the RAM block but are read-only configuration, hence EEPROM.
    area = Area.EEPROM if address < 40 or address >= 80 else Area.RAM
    return ServoRegister(name, address, size, area, access, sign, unit, lo, hi)


_RO, _RW = Access.RO, Access.RW
_U = Unit

REGISTERS: tuple[ServoRegister, ...] = (
    _r("firmware_major", 0, 1, _RO, _U.RAW, 0, 255),
    _r("firmware_minor", 1, 1, _RO, _U.RAW, 0, 255),
    _r("endianness", 2, 1, _RO, _U.RAW, 0, 255),
    _r("servo_major", 3, 1, _RO, _U.RAW, 0, 255),
    _r("servo_minor", 4, 1, _RO, _U.RAW, 0, 255),
    _r("id", 5, 1, _RW, _U.RAW, 0, 253),
    _r("baud_rate", 6, 1, _RW, _U.BAUD, 0, 7),
    _r("return_delay", 7, 1, _RW, _U.DELAY, 0, 254),
    _r("status_return_level", 8, 1, _RW, _U.RAW, 0, 1),
    _r("min_angle_limit", 9, 2, _RW, _U.ANGLE, 0, 4095),
    _r("max_angle_limit", 11, 2, _RW, _U.ANGLE, 0, 4095),
    _r("max_temperature", 13, 1, _RW, _U.CELSIUS, 0, 100),
    _r("max_voltage", 14, 1, _RW, _U.DECIVOLT, 0, 254),
    _r("min_voltage", 15, 1, _RW, _U.DECIVOLT, 0, 254),
    _r("max_torque", 16, 2, _RW, _U.PERMILLE, 0, 1000),
    _r("phase", 18, 1, _RW, _U.RAW, 0, 255),
    _r("unloading_condition", 19, 1, _RW, _U.RAW, 0, 255),
    _r("led_alarm_condition", 20, 1, _RW, _U.RAW, 0, 255),
    _r("position_p", 21, 1, _RW, _U.RAW, 0, 254),
    _r("position_d", 22, 1, _RW, _U.RAW, 0, 254),
    _r("position_i", 23, 1, _RW, _U.RAW, 0, 254),
    _r("min_startup_torque", 24, 1, _RW, _U.PERMILLE, 0, 254),
    _r("integral_limit", 25, 1, _RW, _U.RAW, 0, 254),
    _r("cw_dead_zone", 26, 1, _RW, _U.ANGLE, 0, 16),
    _r("ccw_dead_zone", 27, 1, _RW, _U.ANGLE, 0, 16),
    _r("protection_current", 28, 2, _RW, _U.CURRENT, 0, 2047),
    _r("angle_resolution", 30, 1, _RW, _U.RAW, 1, 128),
    _r("offset", 31, 2, _RW, _U.ANGLE, -2047, 2047, sign=11),
    _r("mode", 33, 1, _RW, _U.RAW, 0, 3),
    _r("protective_torque", 34, 1, _RW, _U.PERCENT, 0, 254),
    _r("protection_time", 35, 1, _RW, _U.TIME_10MS, 0, 254),
    _r("overload_torque", 36, 1, _RW, _U.PERCENT, 0, 254),
    _r("speed_p", 37, 1, _RW, _U.RAW, 0, 254),
    _r("overcurrent_protection_time", 38, 1, _RW, _U.TIME_10MS, 0, 254),
    _r("speed_i", 39, 1, _RW, _U.RAW, 0, 254),
    _r("torque_enable", 40, 1, _RW, _U.RAW, 0, 128),
    _r("acceleration", 41, 1, _RW, _U.ACCELERATION, 0, 254),
    _r("goal_position", 42, 2, _RW, _U.ANGLE, -32767, 32767, sign=15),
    # Goal time in position mode, PWM (0.1 %) in mode 2: the meaning depends on the mode, so it stays raw.
    _r("goal_time", 44, 2, _RW, _U.RAW, -1023, 1023, sign=10),
    _r("goal_speed", 46, 2, _RW, _U.SPEED, -32767, 32767, sign=15),
    _r("torque_limit", 48, 2, _RW, _U.PERMILLE, 0, 1000),
    _r("lock", 55, 1, _RW, _U.RAW, 0, 1),
    _r("present_position", 56, 2, _RO, _U.ANGLE, -32767, 32767, sign=15),
    _r("present_speed", 58, 2, _RO, _U.SPEED, -32767, 32767, sign=15),
    _r("present_load", 60, 2, _RO, _U.PERMILLE, -1023, 1023, sign=10),
    _r("present_voltage", 62, 1, _RO, _U.DECIVOLT, 0, 255),
    _r("present_temperature", 63, 1, _RO, _U.CELSIUS, 0, 255),
    _r("async_write_flag", 64, 1, _RO, _U.RAW, 0, 255),
    _r("servo_status", 65, 1, _RO, _U.RAW, 0, 255),
    _r("moving", 66, 1, _RO, _U.RAW, 0, 255),
    # Mirrors goal_position, so it is assumed to share its sign bit.
    _r("current_goal_position", 67, 2, _RO, _U.ANGLE, -32767, 32767, sign=15),
    # Sign undocumented: kept unsigned.
    _r("present_current", 69, 2, _RO, _U.CURRENT, 0, 65535),
    _r("moving_speed_threshold", 80, 1, _RO, _U.RAW, 0, 255),
    _r("dts", 81, 1, _RO, _U.RAW, 0, 255),
    _r("speed_unit_coefficient", 82, 1, _RO, _U.RAW, 0, 255),
    _r("min_speed_limit", 83, 1, _RO, _U.RAW, 0, 255),
    _r("max_speed_limit", 84, 1, _RO, _U.RAW, 0, 255),
    _r("acceleration_limit", 85, 1, _RO, _U.RAW, 0, 255),
    _r("acceleration_multiplier", 86, 1, _RO, _U.RAW, 0, 255),
)

TABLE_END = max(r.end for r in REGISTERS)
"""First address past the documented memory table (87)."""

BY_NAME: dict[str, ServoRegister] = {r.name: r for r in REGISTERS}
BY_ADDRESS: dict[int, ServoRegister] = {r.address: r for r in REGISTERS}


def register(name: str) -> ServoRegister:
    """Look a register up by name; unknown names raise :class:`EncodeError` naming ``register``."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise EncodeError("register", name, "unknown register") from None


def register_at(address: int) -> ServoRegister | None:
    """The register starting at ``address``, or None."""
    return BY_ADDRESS.get(address)


def registers_in(address: int, length: int) -> list[ServoRegister]:
    """Registers lying entirely inside ``[address, address + length)``, in address order."""
    end = address + length
    return [r for r in REGISTERS if r.address >= address and r.end <= end]


def encode_sign_magnitude(value: int, bit: int) -> int:
    """``(v < 0) << bit | |v|``; the magnitude must fit below the sign bit."""
    magnitude = -value if value < 0 else value
    if magnitude >= 1 << bit:
        raise EncodeError("value", value, f"magnitude does not fit below sign bit {bit}")
    return (1 << bit) | magnitude if value < 0 else magnitude


def decode_sign_magnitude(raw: int, bit: int) -> int:
    """Inverse of :func:`encode_sign_magnitude` (bits above the sign bit count as magnitude, as the SDK does)."""
    sign = 1 << bit
    return -(raw & ~sign) if raw & sign else raw


def encode_raw(reg: ServoRegister, raw: int) -> bytes:
    """A signed value in register units → the register's little-endian bytes (range checked)."""
    if isinstance(raw, bool) or not isinstance(raw, int):
        raise EncodeError(reg.name, raw, "raw value must be an int")
    if not reg.raw_min <= raw <= reg.raw_max:
        raise EncodeError(reg.name, raw, f"outside raw range {reg.raw_min}..{reg.raw_max}")
    word = encode_sign_magnitude(raw, reg.sign_bit) if reg.sign_bit is not None else raw
    return word.to_bytes(reg.size, "little")


def decode_raw(reg: ServoRegister, data: bytes) -> int:
    """The register's little-endian bytes → signed value in register units (no range check: data is data)."""
    word = int.from_bytes(data[: reg.size], "little")
    return decode_sign_magnitude(word, reg.sign_bit) if reg.sign_bit is not None else word


def scale(unit: Unit, speed_unit: float = DEFAULT_SPEED_UNIT) -> float:
    """SI value of one LSB (1.0 for RAW; BAUD is a table, not a scale)."""
    if unit is Unit.SPEED:
        return speed_unit * RAD_PER_STEP
    return _SCALE.get(unit, 1.0)


def to_si(reg: ServoRegister, raw: int, speed_unit: float = DEFAULT_SPEED_UNIT) -> Value:
    """A signed register value → SI (ints stay ints for RAW registers; BAUD codes → bit/s, 0 if unknown)."""
    unit = reg.unit
    if unit is Unit.RAW:
        return raw
    if unit is Unit.BAUD:
        return BAUD_RATES[raw] if 0 <= raw < len(BAUD_RATES) else 0
    return raw * scale(unit, speed_unit)


def from_si(reg: ServoRegister, value: Value, speed_unit: float = DEFAULT_SPEED_UNIT) -> int:
    """An SI value → signed register value, rounded to the nearest LSB and range checked."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise EncodeError(reg.name, value, "value must be a number")
    if not math.isfinite(value):
        raise EncodeError(reg.name, value, "value must be finite")
    unit = reg.unit
    if unit is Unit.BAUD:
        if value not in BAUD_RATES:
            raise EncodeError(reg.name, value, f"baud rate must be one of {BAUD_RATES}")
        return BAUD_RATES.index(int(value))
    if unit is Unit.RAW:
        if value != int(value):
            raise EncodeError(reg.name, value, "raw register takes an integer")
        raw = int(value)
    else:
        raw = round(value / scale(unit, speed_unit))
    if not reg.raw_min <= raw <= reg.raw_max:
        lo, hi = to_si(reg, reg.raw_min, speed_unit), to_si(reg, reg.raw_max, speed_unit)
        raise EncodeError(reg.name, value, f"outside range {lo:.6g}..{hi:.6g} {SI_SYMBOL[unit]}".rstrip())
    return raw
