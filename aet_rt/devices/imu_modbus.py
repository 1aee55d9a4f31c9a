"""WitMotion RS485 IMUs on one Modbus-RTU bus, polled round robin at their distinct addresses.

Each IMU is read at its ``output_rate_hz`` (its poll rate) with one read per contiguous register block of its
content (short gaps merged, as the config's bus budget counts them). The per-request timeout is the wire time of
request and response, two RTU silences, the IMU's ``modbus_response_us``, the adapter latency and a margin.
A response is matched by address and shape; one that completes before the response to *this* request could have
(request end + response wire time) is a leftover and is dropped. An IMU that does not answer degrades alone.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence

from aet_rt.config.devices import MODBUS_BLOCKS, ImuContent
from aet_rt.devices.retry import Retries
from aet_rt.devices.wit_imu import ImuCommandResult, WitImu, pitch_roll_from_quaternion
from aet_rt.runtime import Clock
from aet_rt.transport import ByteStream, LinkClosed
from protocols.witmotion import (
    ExceptionResponse,
    ModbusParser,
    ModbusRequest,
    ModbusResponse,
    ReadRequest,
    ReadResponse,
    WriteRequest,
    WriteResponse,
)
from protocols.witmotion.registers import Register, decode_registers

_SILENCE_CHARS = 3.5
_MAX_GAP = 8
_MARGIN_S = 0.5e-3
_DEG = 0.017453292519943295


def read_blocks(content: Sequence[ImuContent]) -> list[tuple[int, int]]:
    """(start, count) reads covering ``content``; gaps up to 8 registers are read through (cheaper than a
    request, reply and two silences)."""
    merged: list[list[int]] = []
    for start, count in sorted(MODBUS_BLOCKS[c] for c in content):
        if merged and start <= merged[-1][0] + merged[-1][1] + _MAX_GAP:
            merged[-1][1] = max(merged[-1][1], start + count - merged[-1][0])
        else:
            merged.append([start, count])
    return [(s, c) for s, c in merged]


class ModbusImuBus:
    """The poller of one RS485 bus; owns the link's reads."""

    def __init__(self, link: ByteStream, members: Sequence[WitImu], clock: Clock, retries: Retries) -> None:
        self.link, self.members, self.clock, self.retries = link, list(members), clock, retries
        self.parser = ModbusParser("bus")
        self._frames: list[tuple[float, ModbusResponse]] = []
        self._lock = asyncio.Lock()
        self._blocks = {m.name: read_blocks(m.config.content) for m in self.members}
        for m in self.members:  # one parser per bus: its counters (CRC errors, skipped bytes) are the bus's
            m.parser_counters = self.parser.counters

    async def run(self) -> None:
        """Poll until cancelled; a lost link marks every member FAILED and returns."""
        now = self.clock.now()
        due = {m.name: now for m in self.members}
        try:
            while True:
                member = min(self.members, key=lambda m: due[m.name])
                await self.clock.sleep_until(due[member.name])
                async with self._lock:
                    await self._poll(member)
                period = 1.0 / member.config.output_rate_hz
                due[member.name] += period
                if due[member.name] < self.clock.now():  # fell behind: do not catch up, count it
                    member.health.count("poll_overruns")
                    due[member.name] = self.clock.now() + period
        except LinkClosed as exc:
            for m in self.members:
                m.link_lost(exc.reason, self.clock.now())

    async def _poll(self, member: WitImu) -> None:
        values: dict[str, float] = {}
        arrival = self.clock.now()
        for start, count in self._blocks[member.name]:
            request = ReadRequest(member.config.modbus_address, start, count)
            response = await self.transact(member, request)
            if not isinstance(response, ReadResponse):
                return
            values.update(decode_registers(start, response.values))
            arrival = self.clock.now()
        if "gyro_x_dps" in values:
            member.on_rates(values["gyro_x_dps"] * _DEG, values["gyro_y_dps"] * _DEG)
        if "pitch_deg" in values:
            member.on_sample(values["pitch_deg"] * _DEG, values["roll_deg"] * _DEG, arrival)
        elif "q_w" in values:
            pitch, roll = pitch_roll_from_quaternion(values["q_w"], values["q_x"], values["q_y"], values["q_z"])
            member.on_sample(pitch, roll, arrival)

    def timeout_s(self, member: WitImu, request: ModbusRequest) -> float:
        info = self.link.info
        reply = request.response_size if isinstance(request, ReadRequest) else 8
        n_bytes = len(request.encode()) + reply + 2 * _SILENCE_CHARS
        return info.wire_time(round(n_bytes)) + member.config.modbus_response_us * 1e-6 + info.latency_s + _MARGIN_S

    async def transact(self, member: WitImu, request: ModbusRequest) -> ModbusResponse | None:
        """Send ``request``; the matching response, or None after the timeout (counted on ``member``)."""
        frame = request.encode()
        self.link.write(frame)
        self.parser.expect(request)
        start = self.clock.now()
        reply = request.response_size if isinstance(request, ReadRequest) else 8
        earliest = start + self.link.info.wire_time(len(frame) + reply) - 1e-9
        deadline = start + self.timeout_s(member, request)
        while True:
            for k, (t, response) in enumerate(self._frames):
                if response.address == request.address and t >= earliest and _answers(response, request):
                    del self._frames[: k + 1]
                    if isinstance(response, ExceptionResponse):
                        member.health.bad(f"exception {response.code} to {request}", "exceptions")
                        return None
                    return response
                member.health.count("late")
            self._frames.clear()
            if not await self._receive(deadline):
                member.health.bad(f"no response from 0x{request.address:02X}", "timeouts")
                member.publish_health(self.clock.now())
                return None

    async def _receive(self, deadline: float) -> bool:
        remaining = deadline - self.clock.now()
        if remaining <= 0:
            return False
        try:
            async with self.clock.timeout(remaining):
                chunk = await self.link.read(4096)
        except TimeoutError:
            return False
        now = self.clock.now()
        for frame in self.parser.feed(chunk):
            if isinstance(frame, ReadResponse | WriteResponse | ExceptionResponse):
                self._frames.append((now, frame))
        return True

    async def write_register(self, member: WitImu, register: int, value: int, label: str) -> ImuCommandResult:
        """Unlock, write, save (each acknowledged by its echo), then read the register back."""
        address = member.config.modbus_address
        disk = member.config.disk
        async with self._lock:
            for step in (WriteRequest(address, Register.KEY, 0xB588), WriteRequest(address, register, value)):
                if not await self._acked(member, step):
                    return ImuCommandResult(disk, label, False, f"no acknowledgement of {step}")
            await self._acked(member, WriteRequest(address, Register.SAVE, 0))
            for _ in range(self.retries.attempts):
                response = await self.transact(member, ReadRequest(address, register, 1))
                if isinstance(response, ReadResponse):
                    got = response.values[0] & 0xFFFF
                    ok = got == value & 0xFFFF
                    reason = "read back" if ok else f"read back {got}, sent {value}"
                    return ImuCommandResult(disk, label, ok, reason, got)
        return ImuCommandResult(disk, label, False, "no answer to the read-back")

    async def _acked(self, member: WitImu, request: WriteRequest) -> bool:
        for _ in range(self.retries.attempts):
            response = await self.transact(member, request)
            if isinstance(response, WriteResponse):
                return (response.register, response.value) == (request.register, request.value & 0xFFFF)
        return False


def _answers(response: ModbusResponse, request: ModbusRequest) -> bool:
    if isinstance(response, ExceptionResponse):
        return True
    if isinstance(request, ReadRequest):
        return isinstance(response, ReadResponse) and len(response.values) == request.count
    return isinstance(response, WriteResponse) and response.register == request.register
