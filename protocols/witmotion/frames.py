"""WitMotion stream frames ``55 TT D0..D7 SUM`` (IMU → host), one frozen dataclass per kind.

Each frame keeps the raw integers exactly as they came off the wire (``raw``); engineering units are properties,
computed on demand so the parser's hot loop only unpacks and wraps. Scalings follow the WitMotion standard
protocol and its C SDK (WitStandardProtocol_JY901, wit_c_sdk.c / REG.h).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, ClassVar

from protocols.errors import DecodeError, EncodeError

HEADER = 0x55
FRAME_SIZE = 11
STANDARD_GRAVITY = 9.80665
ACC_G_PER_LSB = 16.0 / 32768.0
RATE_DPS_PER_LSB = 2000.0 / 32768.0
ANGLE_DEG_PER_LSB = 180.0 / 32768.0
_DEG = math.pi / 180.0


class FrameType(IntEnum):
    """The type byte of a stream frame (RSW bit n enables 0x50 + n)."""

    TIME = 0x50
    ACCELERATION = 0x51
    ANGULAR_RATE = 0x52
    ANGLE = 0x53
    MAGNETIC = 0x54
    PORT = 0x55
    PRESSURE = 0x56
    GPS_POSITION = 0x57
    GPS_VELOCITY = 0x58
    QUATERNION = 0x59
    GPS_ACCURACY = 0x5A
    RESERVED_5B = 0x5B
    RESERVED_5C = 0x5C
    RESERVED_5D = 0x5D
    RESERVED_5E = 0x5E
    REGISTER_VALUE = 0x5F


_WORDS = struct.Struct("<hhhh")


@dataclass(frozen=True, slots=True)
class TimeFrame:
    """0x50 on-board clock: raw = (YY, MM, DD, hh, mm, ss, ms), year 20YY."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.TIME
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<BBBBBBH")
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("yy", "month", "day", "hour", "minute", "second", "millisecond")
    raw: tuple[int, int, int, int, int, int, int]

    @property
    def year(self) -> int:
        return 2000 + self.raw[0]

    def units(self) -> dict[str, Any]:
        yy, mo, dd, hh, mi, ss, ms = self.raw
        return {"year": 2000 + yy, "month": mo, "day": dd, "hour": hh, "minute": mi, "second": ss, "millisecond": ms}


@dataclass(frozen=True, slots=True)
class AccelerationFrame:
    """0x51: raw = (ax, ay, az, T); ±16 g full scale, T in 0.01 °C."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.ACCELERATION
    LAYOUT: ClassVar[struct.Struct] = _WORDS
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("ax", "ay", "az", "temperature")
    raw: tuple[int, int, int, int]

    @property
    def acceleration_g(self) -> tuple[float, float, float]:
        r = self.raw
        return (r[0] * ACC_G_PER_LSB, r[1] * ACC_G_PER_LSB, r[2] * ACC_G_PER_LSB)

    @property
    def acceleration_mps2(self) -> tuple[float, float, float]:
        k = ACC_G_PER_LSB * STANDARD_GRAVITY
        r = self.raw
        return (r[0] * k, r[1] * k, r[2] * k)

    @property
    def temperature_c(self) -> float:
        return self.raw[3] / 100.0

    def units(self) -> dict[str, Any]:
        return {
            "acceleration_g": list(self.acceleration_g),
            "acceleration_mps2": list(self.acceleration_mps2),
            "temperature_c": self.temperature_c,
        }


@dataclass(frozen=True, slots=True)
class AngularRateFrame:
    """0x52: raw = (wx, wy, wz, aux); ±2000 °/s full scale.

    The 4th word is temperature in 0.01 °C on the JY901/HWT905/WTGAHRS2 firmware (a real WTGAHRS2 capture repeats
    the 0x51 temperature there) and supply voltage in 0.01 V on the Bluetooth models; the official SDK ignores it,
    so it is exposed only as ``aux_hundredths``.
    """

    FRAME_TYPE: ClassVar[FrameType] = FrameType.ANGULAR_RATE
    LAYOUT: ClassVar[struct.Struct] = _WORDS
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("wx", "wy", "wz", "aux")
    raw: tuple[int, int, int, int]

    @property
    def rate_dps(self) -> tuple[float, float, float]:
        r = self.raw
        return (r[0] * RATE_DPS_PER_LSB, r[1] * RATE_DPS_PER_LSB, r[2] * RATE_DPS_PER_LSB)

    @property
    def rate_rads(self) -> tuple[float, float, float]:
        k = RATE_DPS_PER_LSB * _DEG
        r = self.raw
        return (r[0] * k, r[1] * k, r[2] * k)

    @property
    def aux_hundredths(self) -> float:
        return self.raw[3] / 100.0

    def units(self) -> dict[str, Any]:
        return {
            "rate_dps": list(self.rate_dps),
            "rate_rads": list(self.rate_rads),
            "aux_hundredths": self.aux_hundredths,
        }


@dataclass(frozen=True, slots=True)
class AngleFrame:
    """0x53: raw = (roll, pitch, yaw, version); ±180° full scale, 4th word the firmware version."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.ANGLE
    LAYOUT: ClassVar[struct.Struct] = _WORDS
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("roll", "pitch", "yaw", "version")
    raw: tuple[int, int, int, int]

    @property
    def angles_deg(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in degrees."""
        r = self.raw
        return (r[0] * ANGLE_DEG_PER_LSB, r[1] * ANGLE_DEG_PER_LSB, r[2] * ANGLE_DEG_PER_LSB)

    @property
    def angles_rad(self) -> tuple[float, float, float]:
        k = ANGLE_DEG_PER_LSB * _DEG
        r = self.raw
        return (r[0] * k, r[1] * k, r[2] * k)

    @property
    def version(self) -> int:
        return self.raw[3] & 0xFFFF

    def units(self) -> dict[str, Any]:
        roll, pitch, yaw = self.angles_deg
        return {"roll_deg": roll, "pitch_deg": pitch, "yaw_deg": yaw, "version": self.version}


@dataclass(frozen=True, slots=True)
class MagneticFrame:
    """0x54: raw = (hx, hy, hz, T); field in sensor LSB (the scale depends on the magnetometer chip)."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.MAGNETIC
    LAYOUT: ClassVar[struct.Struct] = _WORDS
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("hx", "hy", "hz", "temperature")
    raw: tuple[int, int, int, int]

    @property
    def field_lsb(self) -> tuple[int, int, int]:
        return (self.raw[0], self.raw[1], self.raw[2])

    @property
    def temperature_c(self) -> float:
        return self.raw[3] / 100.0

    def units(self) -> dict[str, Any]:
        return {"field_lsb": list(self.field_lsb), "temperature_c": self.temperature_c}


@dataclass(frozen=True, slots=True)
class PortFrame:
    """0x55: raw = (D0, D1, D2, D3) port status words (ADC counts, pulse width or digital level by DxMODE)."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.PORT
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<HHHH")
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("d0", "d1", "d2", "d3")
    raw: tuple[int, int, int, int]

    def units(self) -> dict[str, Any]:
        return {"ports": list(self.raw)}


@dataclass(frozen=True, slots=True)
class PressureFrame:
    """0x56: raw = (pressure Pa, height cm), int32 each."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.PRESSURE
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<ii")
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("pressure_pa", "height_cm")
    raw: tuple[int, int]

    @property
    def pressure_pa(self) -> float:
        return float(self.raw[0])

    @property
    def height_m(self) -> float:
        return self.raw[1] / 100.0

    def units(self) -> dict[str, Any]:
        return {"pressure_pa": self.pressure_pa, "height_m": self.height_m}


def nmea_to_degrees(value: int) -> float:
    """SDK convention: int32 ``dddmm.mmmmm`` × 1e5, i.e. degrees = v // 1e7, minutes = (v % 1e7) / 1e5."""
    sign = -1.0 if value < 0 else 1.0
    v = abs(value)
    return sign * (v // 10_000_000 + (v % 10_000_000) / 100_000.0 / 60.0)


@dataclass(frozen=True, slots=True)
class GpsPositionFrame:
    """0x57: raw = (lon, lat), int32 in the NMEA ddmm.mmmmm × 1e5 convention."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.GPS_POSITION
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<ii")
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("lon", "lat")
    raw: tuple[int, int]

    @property
    def longitude_deg(self) -> float:
        return nmea_to_degrees(self.raw[0])

    @property
    def latitude_deg(self) -> float:
        return nmea_to_degrees(self.raw[1])

    def units(self) -> dict[str, Any]:
        return {"longitude_deg": self.longitude_deg, "latitude_deg": self.latitude_deg}


@dataclass(frozen=True, slots=True)
class GpsVelocityFrame:
    """0x58: raw = (GPS height dm, course 0.01°, ground speed 0.001 km/h as int32)."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.GPS_VELOCITY
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<hhi")
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("height_dm", "course_cdeg", "speed_mkmh")
    raw: tuple[int, int, int]

    @property
    def height_m(self) -> float:
        return self.raw[0] / 10.0

    @property
    def course_deg(self) -> float:
        return self.raw[1] / 100.0

    @property
    def ground_speed_mps(self) -> float:
        return self.raw[2] / 1000.0 / 3.6

    def units(self) -> dict[str, Any]:
        return {"height_m": self.height_m, "course_deg": self.course_deg, "ground_speed_mps": self.ground_speed_mps}


@dataclass(frozen=True, slots=True)
class QuaternionFrame:
    """0x59: raw = (q0, q1, q2, q3) = (w, x, y, z) × 32768."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.QUATERNION
    LAYOUT: ClassVar[struct.Struct] = _WORDS
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("w", "x", "y", "z")
    raw: tuple[int, int, int, int]

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """Scalar first: (w, x, y, z)."""
        r = self.raw
        return (r[0] / 32768.0, r[1] / 32768.0, r[2] / 32768.0, r[3] / 32768.0)

    def units(self) -> dict[str, Any]:
        return {"quaternion_wxyz": list(self.quaternion)}


@dataclass(frozen=True, slots=True)
class GpsAccuracyFrame:
    """0x5A: raw = (satellites, PDOP, HDOP, VDOP), DOPs in 0.01."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.GPS_ACCURACY
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<Hhhh")
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("satellites", "pdop", "hdop", "vdop")
    raw: tuple[int, int, int, int]

    def units(self) -> dict[str, Any]:
        sv, p, h, v = self.raw
        return {"satellites": sv, "pdop": p / 100.0, "hdop": h / 100.0, "vdop": v / 100.0}


@dataclass(frozen=True, slots=True)
class RegisterValueFrame:
    """0x5F: reply to READADDR, four consecutive registers starting at the one asked for (not in the frame)."""

    FRAME_TYPE: ClassVar[FrameType] = FrameType.REGISTER_VALUE
    LAYOUT: ClassVar[struct.Struct] = _WORDS
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("r0", "r1", "r2", "r3")
    raw: tuple[int, int, int, int]

    def units(self) -> dict[str, Any]:
        return {"registers": list(self.raw)}


@dataclass(frozen=True, slots=True)
class UnknownFrame:
    """A reserved type 0x5B–0x5E with a good checksum: kept (as int16 words) so the stream stays in sync."""

    LAYOUT: ClassVar[struct.Struct] = _WORDS
    RAW_NAMES: ClassVar[tuple[str, ...]] = ("w0", "w1", "w2", "w3")
    frame_type: int
    raw: tuple[int, int, int, int]

    def units(self) -> dict[str, Any]:
        return {"frame_type": self.frame_type}


KnownFrame = (
    TimeFrame
    | AccelerationFrame
    | AngularRateFrame
    | AngleFrame
    | MagneticFrame
    | PortFrame
    | PressureFrame
    | GpsPositionFrame
    | GpsVelocityFrame
    | QuaternionFrame
    | GpsAccuracyFrame
    | RegisterValueFrame
)
WitFrame = KnownFrame | UnknownFrame

FRAME_CLASSES: dict[FrameType, type[KnownFrame]] = {
    cls.FRAME_TYPE: cls
    for cls in (
        TimeFrame,
        AccelerationFrame,
        AngularRateFrame,
        AngleFrame,
        MagneticFrame,
        PortFrame,
        PressureFrame,
        GpsPositionFrame,
        GpsVelocityFrame,
        QuaternionFrame,
        GpsAccuracyFrame,
        RegisterValueFrame,
    )
}
RESERVED_TYPES = frozenset(range(0x5B, 0x5F))


def frame_type_of(frame: WitFrame) -> int:
    return frame.frame_type if isinstance(frame, UnknownFrame) else int(frame.FRAME_TYPE)


def checksum(data: bytes | bytearray | memoryview) -> int:
    """Σ of the bytes (header and type included) & 0xFF."""
    return sum(data) & 0xFF


def encode_frame(frame: WitFrame) -> bytes:
    """The 11 wire bytes of a frame; refuses raw values that do not fit their fields."""
    try:
        body = frame.LAYOUT.pack(*frame.raw)
    except struct.error as exc:
        raise EncodeError("frame.raw", frame.raw, f"does not fit {frame.LAYOUT.format}: {exc}") from None
    head = bytes((HEADER, frame_type_of(frame))) + body
    return head + bytes((checksum(head),))


def decode_frame(data: bytes | bytearray) -> WitFrame:
    """Decode exactly one 11-byte frame; raises DecodeError naming what is wrong."""
    if len(data) != FRAME_SIZE:
        raise DecodeError(f"a stream frame is {FRAME_SIZE} bytes, got {len(data)}")
    if data[0] != HEADER:
        raise DecodeError(f"header 0x{data[0]:02X}, expected 0x55")
    if checksum(data[:10]) != data[10]:
        raise DecodeError(f"checksum 0x{data[10]:02X}, computed 0x{checksum(data[:10]):02X}")
    kind = data[1]
    if kind in RESERVED_TYPES:
        return UnknownFrame(kind, _WORDS.unpack_from(data, 2))
    try:
        cls = FRAME_CLASSES[FrameType(kind)]
    except ValueError:
        raise DecodeError(f"frame type 0x{kind:02X} is outside 0x50-0x5F") from None
    return cls(cls.LAYOUT.unpack_from(data, 2))
