"""WitMotion IMU emulators on a link: the streaming (TTL/RS232) variant and the RS485 Modbus-RTU variant.

Streaming: every 1/RRATE s the enabled frames (RSW, in type order) are sent, stamped with the loop clock; what
does not fit the baud within the period is not sent (the real unit falls behind and drops). Commands
``FF AA REG DL DH`` are decoded from the host's bytes and applied (:class:`~aet_rt.sim.imu.device.WitDevice`).
Modbus: requests for the unit's address are answered after the configured response latency; bad register ranges
get exception 02. On a pty (``pace=True``) bytes are written when their last byte would have crossed the wire.
If the link's baud differs from the unit's, bytes are resampled both ways (:func:`aet_rt.sim.uart.resample`).
"""

from __future__ import annotations

import asyncio
import datetime as _dt
import math
import struct
from collections.abc import Callable

from aet_rt.sim.imu.device import FIRMWARE_VERSION, ImuOutputs, StreamCounters, WitDevice
from aet_rt.sim.uart import resample
from aet_rt.sim.world import World
from aet_rt.transport.base import ByteStream
from aet_rt.transport.errors import LinkClosed
from protocols.witmotion import (
    acceleration_frame,
    angle_frame,
    angular_rate_frame,
    encode_frame,
    magnetic_frame,
    quaternion_frame,
)
from protocols.witmotion.commands import CommandParser
from protocols.witmotion.frames import (
    ACC_G_PER_LSB,
    ANGLE_DEG_PER_LSB,
    FRAME_SIZE,
    HEADER,
    RATE_DPS_PER_LSB,
    FrameType,
    GpsAccuracyFrame,
    GpsPositionFrame,
    GpsVelocityFrame,
    PortFrame,
    PressureFrame,
    RegisterValueFrame,
    TimeFrame,
    WitFrame,
)
from protocols.witmotion.modbus import (
    ExceptionResponse,
    ReadRequest,
    ReadResponse,
    WriteRequest,
    WriteResponse,
)
from protocols.witmotion.modbus_parser import ModbusParser
from protocols.witmotion.registers import REGISTER_COUNT, to_int16

EPOCH = _dt.datetime(2026, 1, 1)  # the on-board clock's date at loop time 0 (the RTC is never set here)
_IDLE_POLL_S = 0.1  # output off: how often the streamer looks at RRATE again
SEA_LEVEL_PA = 101325.0


def frame_for(kind: FrameType, s: ImuOutputs) -> WitFrame:
    """One stream frame of type ``kind`` from a sample (a table: a chain of Enum member lookups cost more than
    building the frame)."""
    return _BUILDERS.get(kind, _gps_accuracy)(s)


def _time_frame(s: ImuOutputs) -> WitFrame:
    t = EPOCH + _dt.timedelta(seconds=s.time_s)
    return TimeFrame((t.year - 2000, t.month, t.day, t.hour, t.minute, t.second, t.microsecond // 1000))


def _gps_accuracy(s: ImuOutputs) -> WitFrame:
    return GpsAccuracyFrame((0, 0, 0, 0))


_BUILDERS: dict[FrameType, Callable[[ImuOutputs], WitFrame]] = {
    FrameType.ACCELERATION: lambda s: acceleration_frame(s.acc_g, s.temperature_c),
    FrameType.ANGULAR_RATE: lambda s: angular_rate_frame(s.gyro_dps, s.temperature_c),
    FrameType.ANGLE: lambda s: angle_frame(s.angles_deg, FIRMWARE_VERSION),
    FrameType.QUATERNION: lambda s: quaternion_frame(s.quaternion_wxyz),
    FrameType.MAGNETIC: lambda s: magnetic_frame(s.mag_lsb, s.temperature_c),
    FrameType.TIME: _time_frame,
    FrameType.PRESSURE: lambda s: PressureFrame((round(SEA_LEVEL_PA - 12.0 * s.height_m), round(100.0 * s.height_m))),
    FrameType.PORT: lambda s: PortFrame((0, 0, 0, 0)),
    FrameType.GPS_POSITION: lambda s: GpsPositionFrame((0, 0)),
    FrameType.GPS_VELOCITY: lambda s: GpsVelocityFrame((0, 0, 0)),
}


def frame_bytes(kind: FrameType, s: ImuOutputs) -> bytes:
    """``encode_frame(frame_for(kind, s))``: the four-word frames straight from the sample (3 IMUs × 4 frames at
    200 Hz; the frame object and its builder's checks cost more than the bytes). Anything the fast path cannot
    take (a non-finite or out-of-range value) goes the builder's way, which raises."""
    words = _FAST_WORDS.get(kind)
    if words is not None:
        try:
            head = _HEAD.pack(HEADER, kind, *words(s))
        except (ValueError, OverflowError, struct.error):
            pass
        else:
            return head + bytes((sum(head) & 0xFF,))
    return encode_frame(frame_for(kind, s))


_HEAD = struct.Struct("<BB4h")  # header, type, the frame's four int16 words (encode_frame adds the checksum)
_Q_LSB = 1.0 / 32768.0
_VERSION_WORD = FIRMWARE_VERSION - 0x10000 if FIRMWARE_VERSION > 0x7FFF else FIRMWARE_VERSION


def _quaternion_word(v: float) -> int:
    raw = round(v / _Q_LSB)
    return 32767 if raw == 32768 else raw  # exactly +1 saturates, as quaternion_frame does


# The raw words protocols.witmotion.build computes (round(value / LSB), the same divisions), without its checks:
# round() raises for NaN/inf and the int16 pack for a value out of range, and then frame_bytes falls back.
_FAST_WORDS: dict[FrameType, Callable[[ImuOutputs], tuple[int, int, int, int]]] = {
    FrameType.ACCELERATION: lambda s: (round(s.acc_g[0] / ACC_G_PER_LSB), round(s.acc_g[1] / ACC_G_PER_LSB),
                                       round(s.acc_g[2] / ACC_G_PER_LSB), round(s.temperature_c / 0.01)),
    FrameType.ANGULAR_RATE: lambda s: (round(s.gyro_dps[0] / RATE_DPS_PER_LSB), round(s.gyro_dps[1] / RATE_DPS_PER_LSB),
                                       round(s.gyro_dps[2] / RATE_DPS_PER_LSB), round(s.temperature_c / 0.01)),
    FrameType.ANGLE: lambda s: (round(((s.angles_deg[0] + 180.0) % 360.0 - 180.0) / ANGLE_DEG_PER_LSB),
                                round(((s.angles_deg[1] + 180.0) % 360.0 - 180.0) / ANGLE_DEG_PER_LSB),
                                round(((s.angles_deg[2] + 180.0) % 360.0 - 180.0) / ANGLE_DEG_PER_LSB), _VERSION_WORD),
    FrameType.QUATERNION: lambda s: (_quaternion_word(s.quaternion_wxyz[0]), _quaternion_word(s.quaternion_wxyz[1]),
                                     _quaternion_word(s.quaternion_wxyz[2]), _quaternion_word(s.quaternion_wxyz[3])),
    FrameType.MAGNETIC: lambda s: (round(s.mag_lsb[0] / 1.0), round(s.mag_lsb[1] / 1.0), round(s.mag_lsb[2] / 1.0),
                                   round(s.temperature_c / 0.01)),
}  # fmt: skip


class _Port:
    """The IMU's UART on a link: baud mismatch, pacing, bit errors, unplugged."""

    def __init__(self, link: ByteStream, device: WitDevice, pace: bool) -> None:
        self.link = link
        self.device = device
        self.pace = pace
        self.link_baud = link.info.baud
        self.tx_free = -math.inf
        self.handles: list[asyncio.TimerHandle] = []

    @property
    def byte_time(self) -> float:
        return self.link.info.bits_per_byte / self.device.baud

    def heard(self, data: bytes) -> bytes:
        if self.link_baud is None or self.link_baud == self.device.baud:
            return data
        return resample(data, self.link_baud, self.device.baud)

    def send_at(self, start: float, data: bytes) -> float:
        """Transmit ``data`` from ``start`` (or when the UART is free); returns when its last byte is out."""
        loop = asyncio.get_running_loop()
        start = max(start, self.tx_free)
        end = start + len(data) * self.byte_time
        self.tx_free = end
        out = self.device.corrupt(data)
        if self.link_baud is not None and self.link_baud != self.device.baud:
            out = resample(out, self.device.baud, self.link_baud)
        at = end if self.pace else start
        if at <= loop.time():
            self._write(out)
        else:
            self.handles.append(loop.call_at(at, self._write, out))
            self.handles = [h for h in self.handles if h.when() >= loop.time()]
        return end

    def _write(self, data: bytes) -> None:
        if data:
            # not contextlib.suppress: a context manager per write cost more than the write (600/s)
            try:  # noqa: SIM105
                self.link.write(data)
            except LinkClosed:
                pass

    def cancel(self) -> None:
        for h in self.handles:
            h.cancel()
        self.handles.clear()


class WitStreamEmulator:
    """A streaming WitMotion IMU on end disk ``disk``, serving the device end of ``link``.

    The period is a chain of loop timers (one callback per period, no task wake-up); a command that changes the
    rate restarts the schedule at once, as the unit does."""

    def __init__(self, link: ByteStream, device: WitDevice, world: World, disk: int, *, pace: bool = False) -> None:
        self.device = device
        self.world = world
        self.disk = disk
        self.port = _Port(link, device, pace)
        self.counters = StreamCounters()
        self._commands = CommandParser()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._timer: asyncio.Handle | None = None
        self._rate: float | None = None
        self._next_at = 0.0

    async def serve(self) -> None:
        loop = self._loop = asyncio.get_running_loop()
        self._rate = self.device.rate_hz
        self._next_at = loop.time()
        self._timer = loop.call_soon(self._period)
        try:
            await self._receive()
        finally:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            self.port.cancel()

    async def _receive(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            try:
                data = await self.port.link.read(4096)
            except LinkClosed:
                return
            if self.device.faults.unplugged:
                continue
            for cmd in self._commands.feed(self.port.heard(data)):
                self.counters.commands += 1
                if not self.device.command(cmd.register, cmd.value, loop.time()):
                    self.counters.commands_refused += 1
            self._commanded(loop.time())

    def _commanded(self, now: float) -> None:
        """After commands: answer register reads now; a new rate starts a new schedule now."""
        self._reply_registers(now)
        if self.device.rate_hz != self._rate:
            self._rate, self._next_at = self.device.rate_hz, now
            if self._timer is not None:
                self._timer.cancel()
            self._period()

    def _period(self) -> None:
        loop = self._loop
        assert loop is not None
        now = loop.time()
        rate = self._rate
        period = 1.0 / rate if rate else _IDLE_POLL_S
        if rate and not self.device.faults.unplugged:
            self._tick(now, period)
        self._next_at += period
        if self._next_at < now:
            self._next_at = now + period  # late: skip, never catch up
        self._timer = loop.call_at(self._next_at, self._period)

    def _reply_registers(self, now: float) -> None:
        d = self.device
        while d.read_requests:
            start = d.read_requests.pop(0)
            if d.faults.unplugged or not 0 <= start <= REGISTER_COUNT - 4:
                continue
            words = tuple(to_int16(v) for v in d.register_block(start, 4))
            self.port.send_at(now, encode_frame(RegisterValueFrame(words)))  # type: ignore[arg-type]
            self.counters.register_replies += 1

    def _tick(self, now: float, period: float) -> None:
        d = self.device
        sample = d.sample(self.world.end_disks, self.disk, now, float(self.world.quad.state.position_m[2]))
        kinds = d.frame_types()
        # The UART takes a frame only if it can start sending it before the next period begins; the rest of
        # this period's set is lost (the unit falls behind and drops, it does not queue without bound).
        start = max(now, self.port.tx_free)
        frame_s = FRAME_SIZE * self.port.byte_time
        fit = max(0, min(len(kinds), math.ceil((now + period - start) / frame_s - 1e-9)))
        self.counters.periods += 1
        self.counters.frames_sent += fit
        self.counters.frames_dropped += len(kinds) - fit
        if fit:
            data = b"".join([frame_bytes(k, sample) for k in kinds[:fit]])
            self.port.send_at(now, data)


class WitModbusEmulator:
    """RS485 WitMotion IMUs (one or several addresses on one bus) answering Modbus-RTU reads and writes."""

    def __init__(
        self,
        link: ByteStream,
        units: list[tuple[WitDevice, int]],
        world: World,
        *,
        response_s: float = 0.002,
        pace: bool = False,
    ) -> None:
        self.units = units
        self.world = world
        self.response_s = response_s
        self.ports = {id(d): _Port(link, d, pace) for d, _ in units}
        self.link = link
        self.counters = StreamCounters()
        self._parser = ModbusParser("host")

    async def serve(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            while True:
                try:
                    data = await self.link.read(4096)
                except LinkClosed:
                    return
                now = loop.time()
                for frame in self._parser.feed(data):
                    if isinstance(frame, ReadRequest | WriteRequest):
                        self._answer(frame, now)
        finally:
            for port in self.ports.values():
                port.cancel()

    def _answer(self, request: ReadRequest | WriteRequest, now: float) -> None:
        for device, disk in self.units:
            if device.address != request.address or device.faults.unplugged:
                continue
            reply = self._reply(device, disk, request, now)
            self.ports[id(device)].send_at(now + self.response_s, reply)
            self.counters.modbus_replies += 1

    def _reply(self, device: WitDevice, disk: int, request: ReadRequest | WriteRequest, now: float) -> bytes:
        if isinstance(request, WriteRequest):
            device.command(request.register, request.value, now)
            return WriteResponse(request.address, request.register, request.value).encode()
        start, count = request.start, request.count
        if not 1 <= count <= 125 or start + count > REGISTER_COUNT:
            self.counters.modbus_exceptions += 1
            return ExceptionResponse(request.address, 0x03, 0x02).encode()
        device.sample(self.world.end_disks, disk, now, float(self.world.quad.state.position_m[2]))
        values = tuple(to_int16(v) for v in device.register_block(start, count))
        return ReadResponse(request.address, values).encode()
