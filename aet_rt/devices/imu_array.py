"""The end-disk IMUs (WitMotion × 3): stream IMUs on their own links, RS485 IMUs polled on shared Modbus buses.

    imus = ImuArray(cfg.devices.imus, links, clock, store.claim("imu", ImuArray.fields(cfg.devices.imus)))
    side task: await imus.run()                  # readers, pollers and the staleness watchdog
    result = await imus.set_output_rate(2, 100)  # ImuCommandResult: ok only when read back

``links`` parallels the configs; Modbus IMUs that share a bus are given the same link object. Every IMU
publishes :class:`EndDiskAttitude` (``Fields.end_disk(disk - 1)``) on each sample and its health
(``Fields.health(f"{name}{disk}")``); a silent IMU turns stale after its ``stale_timeout_s`` and degrades alone.

Stream commands have no acknowledgement: each is sent as unlock → command → save (10 ms apart), then verified by
reading the register back with READADDR (0x27), which the IMU answers with a 0x5F frame. A baud change is
verified only when a ``reopen`` callback can open the link at the new baud and samples arrive there.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Iterable, Sequence
from typing import Any

from aet_rt.config.devices import ImuConfig, ImuContent, ImuProtocol
from aet_rt.devices.errors import DriverArgumentError
from aet_rt.devices.imu_modbus import ModbusImuBus
from aet_rt.devices.retry import Retries
from aet_rt.devices.wit_imu import ImuCommandResult, WitImu, pitch_roll_from_quaternion
from aet_rt.runtime import Clock
from aet_rt.state import FieldKey, Fields, Publisher
from aet_rt.transport import ByteStream, LinkClosed, receive
from protocols.errors import EncodeError
from protocols.witmotion import (
    AngleFrame,
    AngularRateFrame,
    Calibration,
    FrameType,
    QuaternionFrame,
    RegisterValueFrame,
    WitParser,
    configure_sequence,
    encode_baud,
    encode_calibration,
    encode_content,
    encode_output_rate,
    encode_read_registers,
)
from protocols.witmotion.commands import BaudRate
from protocols.witmotion.registers import Register

Reopen = Callable[[int], Awaitable[ByteStream]]
_COMMAND_GAP_S = 0.010
_READBACK_TIMEOUT_S = 0.1


class _StreamImu:
    """One stream IMU's link: the reader and the command channel."""

    def __init__(self, imu: WitImu, link: ByteStream, clock: Clock, retries: Retries) -> None:
        self.imu, self.link, self.clock, self.retries = imu, link, clock, retries
        self.parser = WitParser()
        imu.parser_counters = self.parser.counters
        self.use_quaternion = ImuContent.ANGLE not in imu.config.content
        self._register_event = asyncio.Event()

    async def run(self) -> None:
        while True:
            link = self.link
            reason = await receive(link, self._on_bytes)
            if self.link is not link:  # replaced (reopened at another baud): read the new one
                continue
            self.imu.link_lost(reason, self.clock.now())
            return

    def _on_bytes(self, chunk: bytes) -> None:
        self._dispatch(chunk, self.clock.now())

    def _dispatch(self, chunk: bytes, now: float) -> None:
        imu = self.imu
        for frame in self.parser.feed(chunk):
            if isinstance(frame, AngularRateFrame):
                wx, wy, _ = frame.rate_rads
                imu.on_rates(wx, wy)
            elif isinstance(frame, AngleFrame):
                roll, pitch, _ = frame.angles_rad
                imu.on_sample(pitch, roll, now)
            elif isinstance(frame, QuaternionFrame) and self.use_quaternion:
                imu.on_sample(*pitch_roll_from_quaternion(*frame.quaternion), now)
            elif isinstance(frame, RegisterValueFrame):
                imu.register_frames.append((now, frame.raw))
                self._register_event.set()

    async def write_register(self, command: bytes, register: int, expected: int, label: str) -> ImuCommandResult:
        disk = self.imu.config.disk
        try:
            for frame in configure_sequence(command):
                self.link.write(frame)
                await self.clock.sleep(_COMMAND_GAP_S)
        except LinkClosed as exc:
            return ImuCommandResult(disk, label, False, f"link lost: {exc.reason}")
        got: int | None = None
        for _ in range(self.retries.attempts):
            got = await self._read_back(register)
            if got is not None:
                break
        if got is None:
            return ImuCommandResult(disk, label, False, "no 0x5F reply to READADDR: is the IMU there?")
        ok = got == expected & 0xFFFF
        return ImuCommandResult(
            disk, label, ok, "read back" if ok else f"read back 0x{got:04X}, sent 0x{expected:04X}", got
        )

    async def _read_back(self, register: int) -> int | None:
        self.imu.register_frames.clear()
        self._register_event.clear()
        try:
            self.link.write(encode_read_registers(register))
        except LinkClosed:
            return None
        try:
            async with self.clock.timeout(_READBACK_TIMEOUT_S):
                await self._register_event.wait()
        except TimeoutError:
            return None
        return self.imu.register_frames[-1][1][0] & 0xFFFF


class ImuArray:
    """All end-disk IMUs; see the module docstring."""

    @staticmethod
    def fields(configs: Sequence[ImuConfig], name: str = "imu") -> list[FieldKey[Any]]:
        keys: list[FieldKey[Any]] = [Fields.end_disk(c.disk - 1) for c in configs]
        return keys + [Fields.health(f"{name}{c.disk}") for c in configs]

    def __init__(
        self,
        configs: Sequence[ImuConfig],
        links: Sequence[ByteStream],
        clock: Clock,
        publisher: Publisher,
        *,
        name: str = "imu",
        retries: Retries | None = None,
        reopen: dict[int, Reopen] | None = None,
    ) -> None:
        if len(configs) != len(links):
            raise DriverArgumentError("links", len(links), f"need one link per IMU config ({len(configs)})")
        self.clock = clock
        self.imus = [WitImu(c, publisher, f"{name}{c.disk}") for c in configs]
        self._by_disk = {imu.config.disk: imu for imu in self.imus}
        self._reopen = reopen or {}
        self.retries = retries or Retries()
        self._streams: dict[int, _StreamImu] = {}
        self._modbus: dict[int, ModbusImuBus] = {}
        groups: dict[int, tuple[ByteStream, list[WitImu]]] = {}
        for imu, link in zip(self.imus, links, strict=True):
            if imu.config.protocol is ImuProtocol.SERIAL_STREAM:
                self._streams[imu.config.disk] = _StreamImu(imu, link, clock, self.retries)
            else:
                groups.setdefault(id(link), (link, []))[1].append(imu)
        for link, members in groups.values():
            bus = ModbusImuBus(link, members, clock, self.retries)
            for m in members:
                self._modbus[m.config.disk] = bus

    def imu(self, disk: int) -> WitImu:
        return self._by_disk[disk]

    async def run(self) -> None:
        """Read, poll and watch until cancelled. A lost link ends only the IMUs on it."""
        buses = {id(b): b for b in self._modbus.values()}
        workers = [s.run() for s in self._streams.values()] + [b.run() for b in buses.values()]
        tasks = [asyncio.create_task(w) for w in workers]
        try:
            await self._watch()
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    async def _watch(self) -> None:
        period = min(imu.config.stale_timeout_s for imu in self.imus) / 2
        while True:
            await self.clock.sleep(period)
            now = self.clock.now()
            for imu in self.imus:
                imu.check(now)

    # --- commands ----------------------------------------------------------------------------------------------

    async def set_output_rate(self, disk: int, hz: float) -> ImuCommandResult:
        """RRATE (stream IMUs; Modbus IMUs are polled, their rate is the poll rate)."""
        try:
            command = encode_output_rate(hz)
        except EncodeError as exc:
            return ImuCommandResult(disk, "output_rate", False, str(exc))
        return await self._write(disk, command, Register.RRATE, "output_rate")

    async def set_content(self, disk: int, types: Iterable[FrameType]) -> ImuCommandResult:
        try:
            command = encode_content(types)
        except EncodeError as exc:
            return ImuCommandResult(disk, "content", False, str(exc))
        return await self._write(disk, command, Register.RSW, "content")

    async def calibrate(self, disk: int, mode: Calibration) -> ImuCommandResult:
        try:
            command = encode_calibration(mode)
        except EncodeError as exc:
            return ImuCommandResult(disk, "calibration", False, str(exc))
        return await self._write(disk, command, Register.CALSW, "calibration")

    async def set_baud(self, disk: int, baud: int) -> ImuCommandResult:
        """BAUD; verified by samples arriving on the link reopened at ``baud`` (needs ``reopen[disk]``)."""
        try:
            command = encode_baud(baud)
        except EncodeError as exc:
            return ImuCommandResult(disk, "baud", False, str(exc))
        stream = self._streams.get(disk)
        if stream is None:
            return ImuCommandResult(disk, "baud", False, "baud changes are for stream IMUs")
        for frame in configure_sequence(command):
            try:
                stream.link.write(frame)
            except LinkClosed as exc:
                return ImuCommandResult(disk, "baud", False, f"link lost: {exc.reason}")
            await self.clock.sleep(_COMMAND_GAP_S)
        reopen = self._reopen.get(disk)
        if reopen is None:
            return ImuCommandResult(disk, "baud", False, "sent; unverified: no way to reopen the link at the new baud")
        return await self._verify_baud(stream, reopen, baud)

    async def _verify_baud(self, stream: _StreamImu, reopen: Reopen, baud: int) -> ImuCommandResult:
        disk = stream.imu.config.disk
        try:
            new = await reopen(BaudRate[f"B{baud}"].bits_per_second)
        except (OSError, LinkClosed) as exc:
            return ImuCommandResult(disk, "baud", False, f"cannot reopen at {baud}: {exc}")
        old, stream.link = stream.link, new
        await old.close()
        before = stream.imu.last_sample
        await self.clock.sleep(max(0.1, 4.0 / stream.imu.config.output_rate_hz))
        ok = stream.imu.last_sample > before
        return ImuCommandResult(disk, "baud", ok, "samples at the new baud" if ok else f"no samples at {baud} baud")

    async def _write(self, disk: int, command: bytes, register: int, label: str) -> ImuCommandResult:
        if disk not in self._by_disk:
            return ImuCommandResult(disk, label, False, f"no IMU on end disk {disk}")
        stream = self._streams.get(disk)
        if stream is not None:
            return await stream.write_register(command, register, command[3] | command[4] << 8, label)
        value = command[3] | command[4] << 8
        return await self._modbus[disk].write_register(self._by_disk[disk], register, value, label)
