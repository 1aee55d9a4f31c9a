"""Host → IMU commands of the stream protocol: ``FF AA REG DL DH`` (no reply, no checksum).

A write only takes effect after the unlock (KEY ← 0xB588) and is made permanent by SAVE ← 0, all within 10 s;
:func:`configure_sequence` returns that triple. :class:`CommandParser` decodes captures of the host direction.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum

from protocols.errors import EncodeError
from protocols.stream import Located, ParserCounters, Skipped, StreamEvent, Truncated
from protocols.witmotion.frames import FrameType
from protocols.witmotion.registers import REGISTER_COUNT, Register, register_name

COMMAND_HEADER = b"\xff\xaa"
COMMAND_SIZE = 5
UNLOCK_KEY = 0xB588


class OutputRate(IntEnum):
    """RRATE codes. 125 Hz exists only on the WT931; SINGLE sends one set of packets, OFF stops output."""

    HZ_0_2 = 0x01
    HZ_0_5 = 0x02
    HZ_1 = 0x03
    HZ_2 = 0x04
    HZ_5 = 0x05
    HZ_10 = 0x06
    HZ_20 = 0x07
    HZ_50 = 0x08
    HZ_100 = 0x09
    HZ_125 = 0x0A
    HZ_200 = 0x0B
    SINGLE = 0x0C
    OFF = 0x0D


OUTPUT_RATE_HZ: dict[float, OutputRate] = {
    0.2: OutputRate.HZ_0_2,
    0.5: OutputRate.HZ_0_5,
    1.0: OutputRate.HZ_1,
    2.0: OutputRate.HZ_2,
    5.0: OutputRate.HZ_5,
    10.0: OutputRate.HZ_10,
    20.0: OutputRate.HZ_20,
    50.0: OutputRate.HZ_50,
    100.0: OutputRate.HZ_100,
    125.0: OutputRate.HZ_125,
    200.0: OutputRate.HZ_200,
}


class BaudRate(IntEnum):
    """BAUD codes of the UART."""

    B4800 = 0x01
    B9600 = 0x02
    B19200 = 0x03
    B38400 = 0x04
    B57600 = 0x05
    B115200 = 0x06
    B230400 = 0x07
    B460800 = 0x08
    B921600 = 0x09

    @property
    def bits_per_second(self) -> int:
        return int(self.name[1:])


class Calibration(IntEnum):
    """CALSW modes. Accelerometer calibration is GYRO_ACC (device level and still); NORMAL ends any mode.

    The SDK starts magnetometer calibration with MAGNETIC_MIN_MAX (rotate through all axes) and stops it
    with NORMAL; ANGLE_Z_RESET zeroes the yaw.
    """

    NORMAL = 0x00
    GYRO_ACC = 0x01
    MAGNETIC = 0x02
    ALTITUDE_RESET = 0x03
    ANGLE_Z_RESET = 0x04
    ACC_LEFT = 0x05
    ACC_RIGHT = 0x06
    MAGNETIC_MIN_MAX = 0x07
    REFERENCE_ANGLE = 0x08
    MAGNETIC_TWO_STEP = 0x09
    HEXAHEDRON = 0x12


class Orientation(IntEnum):
    """ORIENT (0x23): how the module is installed."""

    HORIZONTAL = 0
    VERTICAL = 1


@dataclass(frozen=True, slots=True)
class RegisterWrite:
    """One register write ``FF AA REG DL DH``; ``value`` is the unsigned 16-bit word."""

    register: int
    value: int

    @property
    def name(self) -> str:
        return register_name(self.register)

    def encode(self) -> bytes:
        return encode_command(self.register, self.value)


def encode_command(register: int, value: int) -> bytes:
    """Write ``value`` (−32768..65535; negatives as int16) into ``register``."""
    if not 0 <= register < REGISTER_COUNT:
        raise EncodeError("register", register, f"must be 0x00..0x{REGISTER_COUNT - 1:02X}")
    if not -0x8000 <= value <= 0xFFFF:
        raise EncodeError("value", value, "must fit 16 bits")
    word = value & 0xFFFF
    return bytes((0xFF, 0xAA, register, word & 0xFF, word >> 8))


def encode_unlock() -> bytes:
    return encode_command(Register.KEY, UNLOCK_KEY)


def encode_save() -> bytes:
    return encode_command(Register.SAVE, 0x0000)


def encode_restart() -> bytes:
    """SAVE ← 0xFF: software reset (SAVE_SWRST)."""
    return encode_command(Register.SAVE, 0x00FF)


def encode_output_rate(hz: float | OutputRate) -> bytes:
    """RRATE from a rate in Hz (0.2 … 200), or an :class:`OutputRate` for SINGLE / OFF."""
    if isinstance(hz, OutputRate):
        return encode_command(Register.RRATE, hz)
    code = OUTPUT_RATE_HZ.get(float(hz)) if isinstance(hz, int | float) and math.isfinite(hz) else None
    if code is None:
        rates = ", ".join(f"{r:g}" for r in OUTPUT_RATE_HZ)
        raise EncodeError("hz", hz, f"unsupported output rate; the IMU offers {rates} Hz")
    return encode_command(Register.RRATE, code)


def encode_baud(baud: int | BaudRate) -> bytes:
    """BAUD from a rate in bit/s; a new rate applies at once (no save needed on most firmware)."""
    if isinstance(baud, BaudRate):
        return encode_command(Register.BAUD, baud)
    try:
        code = BaudRate[f"B{int(baud)}"] if isinstance(baud, int) else None
    except KeyError:
        code = None
    if code is None:
        rates = ", ".join(str(b.bits_per_second) for b in BaudRate)
        raise EncodeError("baud", baud, f"unsupported baud rate; the IMU offers {rates}")
    return encode_command(Register.BAUD, code)


RSW_TYPES = frozenset(t for t in FrameType if t <= FrameType.GPS_ACCURACY)


def content_mask(types: Iterable[FrameType]) -> int:
    """RSW bit n enables frame 0x50 + n (default 0x1E: acc, gyro, angle, mag)."""
    mask = 0
    for t in types:
        if t not in RSW_TYPES:
            raise EncodeError("types", t, "only 0x50..0x5A can be enabled in RSW")
        mask |= 1 << (t - FrameType.TIME)
    if not mask:
        raise EncodeError("types", (), "at least one frame type must be enabled")
    return mask


def encode_content(types: Iterable[FrameType]) -> bytes:
    return encode_command(Register.RSW, content_mask(types))


def encode_calibration(mode: Calibration) -> bytes:
    if not isinstance(mode, Calibration):
        raise EncodeError("mode", mode, "must be a Calibration")
    return encode_command(Register.CALSW, mode)


def accel_calibration_start() -> list[bytes]:
    """Unlock, CALSW ← GYRO_ACC: the module must lie level and still (the SDK's WitStartAccCali)."""
    return [encode_unlock(), encode_calibration(Calibration.GYRO_ACC)]


def accel_calibration_stop() -> list[bytes]:
    """CALSW ← NORMAL, then save the offsets (WitStopAccCali)."""
    return [encode_calibration(Calibration.NORMAL), encode_save()]


def mag_calibration_start() -> list[bytes]:
    """Unlock, CALSW ← MAGNETIC_MIN_MAX: then turn the module slowly about all three axes (WitStartMagCali)."""
    return [encode_unlock(), encode_calibration(Calibration.MAGNETIC_MIN_MAX)]


def mag_calibration_stop() -> list[bytes]:
    """Unlock, CALSW ← NORMAL (WitStopMagCali; the firmware keeps the new range)."""
    return [encode_unlock(), encode_calibration(Calibration.NORMAL)]


def encode_orientation(orientation: Orientation) -> bytes:
    if not isinstance(orientation, Orientation):
        raise EncodeError("orientation", orientation, "must be an Orientation")
    return encode_command(Register.ORIENT, orientation)


def encode_device_address(address: int) -> bytes:
    """IICADDR (0x1A): the I²C address, which is also the Modbus slave address of the RS485 models."""
    if not isinstance(address, int) or not 0x01 <= address <= 0x7F:
        raise EncodeError("address", address, "must be 0x01..0x7F")
    return encode_command(Register.IICADDR, address)


def encode_read_registers(start: int) -> bytes:
    """READADDR (0x27): the IMU answers with a 0x5F frame holding registers start..start+3."""
    if not isinstance(start, int) or not 0 <= start <= REGISTER_COUNT - 4:
        raise EncodeError("start", start, f"must be 0x00..0x{REGISTER_COUNT - 4:02X}")
    return encode_command(Register.READADDR, start)


def configure_sequence(command: bytes) -> list[bytes]:
    """unlock → command → save: send them in order, ~10 ms apart, within 10 s."""
    if len(command) != COMMAND_SIZE or command[:2] != COMMAND_HEADER:
        raise EncodeError("command", command, "must be one encoded FF AA REG DL DH command")
    return [encode_unlock(), bytes(command), encode_save()]


CommandEvent = StreamEvent[RegisterWrite]


class CommandParser:
    """Decodes the host → IMU direction. No checksum exists, so a candidate is only rejected (slide one byte)
    when its register lies outside the register file; ``feed`` never raises."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._base = 0
        self.counters = ParserCounters()

    def feed(self, data: bytes | bytearray | memoryview) -> list[RegisterWrite]:
        return [e.frame for e in self.feed_events(data) if isinstance(e, Located)]

    def feed_events(self, data: bytes | bytearray | memoryview) -> list[CommandEvent]:
        buf = self._buf
        buf += data
        n = len(buf)
        events: list[CommandEvent] = []
        gap = i = 0
        while True:
            j = buf.find(COMMAND_HEADER, i)
            if j < 0:
                # keep a trailing 0xFF: it may be the first half of the next header
                i = n - 1 if n and buf[-1] == 0xFF else n
                i = max(i, gap)
                break
            if j + 2 < n and buf[j + 2] >= REGISTER_COUNT:
                i = j + 1
                continue
            if j + COMMAND_SIZE > n:
                i = j
                break
            self._gap(events, gap, j)
            word = buf[j + 3] | buf[j + 4] << 8
            events.append(Located(self._base + j, RegisterWrite(buf[j + 2], word), bytes(buf[j : j + COMMAND_SIZE])))
            self.counters.frames += 1
            i = gap = j + COMMAND_SIZE
        self._gap(events, gap, i)
        del buf[:i]
        self._base += i
        return events

    def _gap(self, events: list[CommandEvent], start: int, stop: int) -> None:
        if stop > start:
            self.counters.bytes_skipped += stop - start
            events.append(Skipped(self._base + start, bytes(self._buf[start:stop])))

    def flush(self) -> list[CommandEvent]:
        if not self._buf:
            return []
        event = Truncated(self._base, bytes(self._buf))
        self.counters.truncated += 1
        self._base += len(self._buf)
        self._buf.clear()
        return [event]
