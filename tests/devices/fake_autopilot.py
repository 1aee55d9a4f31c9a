"""A small scripted MAVLink autopilot for FlightLink tests, built on pymavlink directly (the independent side).

It streams telemetry at fixed rates from loop timers, answers COMMAND_LONG with COMMAND_ACK (knobs: drop the
first N of a command, refuse, answer IN_PROGRESS first), serves PARAM_* from a dict (PX4 bytewise or ArduPilot
C-cast integers; list replies may skip indices that are then only served on a read by index), answers
TIMESYNC, and can go silent. Everything it receives is kept in ``received``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import struct
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import all as mavlink

from aet_rt.transport import ByteStream, LinkClosed

PX4 = mavlink.MAV_AUTOPILOT_PX4
ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
_INT_FORMATS = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}


@dataclass
class Telemetry:
    """What the fake reports, in MAVLink units and frames (NED / FRD)."""

    q_ned: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    rates_frd: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)  # roll, pitch, yaw
    accel_mg: tuple[int, int, int] = (0, 0, -1000)
    gyro_mrad_s: tuple[int, int, int] = (0, 0, 0)
    highres_accel: tuple[float, float, float] = (0.0, 0.0, -9.80665)
    highres_gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    voltage_mv: int = 16_200
    current_ca: int = 1_250
    remaining_pct: int = 87
    landed_state: int = mavlink.MAV_LANDED_STATE_ON_GROUND


@dataclass
class Knobs:
    drop_first: dict[int, int] = field(default_factory=dict)  # command id → ACKs still to withhold
    refuse: dict[int, int] = field(default_factory=dict)  # command id → MAV_RESULT
    in_progress: dict[int, float] = field(default_factory=dict)  # command id → seconds until the final ACK
    silent: bool = False
    list_skip: set[int] = field(default_factory=set)  # param indices left out of list replies
    readonly: set[str] = field(default_factory=set)  # PARAM_SET is answered with the old value


class FakeAutopilot:
    def __init__(
        self,
        endpoint: ByteStream,
        *,
        system: int = 1,
        component: int = 1,
        autopilot: int = PX4,
        rates: dict[str, float] | None = None,
        params: dict[str, tuple[float, int]] | None = None,
        signing_key: bytes | None = None,
        signing_timestamp: int = 0,
    ) -> None:
        self.endpoint = endpoint
        self.autopilot = autopilot
        self.mav = mavlink.MAVLink(None, system, component)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = signing_timestamp
        self.rates = dict(rates if rates is not None else {"HEARTBEAT": 1.0})
        self.params = dict(params or {})
        self.knobs = Knobs()
        self.telemetry = Telemetry()
        self.armed = False
        self.custom_mode = 0
        self.base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        self.received: list[tuple[float, Any]] = []
        self.sent: dict[str, int] = {}
        self._timers: dict[str, asyncio.TimerHandle] = {}
        self._reader: asyncio.Task[None] | None = None

    # -- life cycle -------------------------------------------------------------------------------------------

    async def __aenter__(self) -> FakeAutopilot:
        self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    def start(self) -> None:
        self._reader = asyncio.create_task(self._read_loop(), name="fake_autopilot.reader")
        for name in list(self.rates):
            self.set_rate(name, self.rates[name])

    async def stop(self) -> None:
        for handle in self._timers.values():
            handle.cancel()
        self._timers.clear()
        if self._reader is not None:
            self._reader.cancel()
            await asyncio.gather(self._reader, return_exceptions=True)

    def set_rate(self, name: str, rate_hz: float) -> None:
        """Stream ``name`` at ``rate_hz`` (0 stops it), phase starting now."""
        old = self._timers.pop(name, None)
        if old is not None:
            old.cancel()
        self.rates[name] = rate_hz
        if rate_hz > 0:
            self._tick(name, asyncio.get_running_loop().time(), 1.0 / rate_hz)

    def _tick(self, name: str, due: float, period: float) -> None:
        self.send_now(name)
        loop = asyncio.get_running_loop()
        self._timers[name] = loop.call_at(due + period, self._tick, name, due + period, period)

    # -- sending ----------------------------------------------------------------------------------------------

    def send(self, msg: Any) -> bytes:
        if self.knobs.silent:
            return b""
        frame = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sent[msg.get_type()] = self.sent.get(msg.get_type(), 0) + 1
        with contextlib.suppress(LinkClosed):
            self.endpoint.write(frame)
        return frame

    def send_now(self, name: str) -> None:
        builder = getattr(self, f"_msg_{name.lower()}", None)
        if builder is not None:
            self.send(builder())

    def _boot_ms(self) -> int:
        return int(asyncio.get_running_loop().time() * 1000) & 0xFFFFFFFF

    def _msg_heartbeat(self) -> Any:
        base = self.base_mode | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, self.autopilot, base, self.custom_mode, status)

    def _msg_attitude_quaternion(self) -> Any:
        t = self.telemetry
        return self.mav.attitude_quaternion_encode(self._boot_ms(), *t.q_ned, *t.rates_frd)

    def _msg_attitude(self) -> Any:
        t = self.telemetry
        return self.mav.attitude_encode(self._boot_ms(), *t.euler_ned, *t.rates_frd)

    def _msg_scaled_imu(self) -> Any:
        t = self.telemetry
        return self.mav.scaled_imu_encode(self._boot_ms(), *t.accel_mg, *t.gyro_mrad_s, 0, 0, 0)

    def _msg_raw_imu(self) -> Any:
        t = self.telemetry
        return self.mav.raw_imu_encode(self._boot_ms() * 1000, *t.accel_mg, *t.gyro_mrad_s, 0, 0, 0)

    def _msg_highres_imu(self) -> Any:
        t = self.telemetry
        return self.mav.highres_imu_encode(self._boot_ms() * 1000, *t.highres_accel, *t.highres_gyro,
                                           0, 0, 0, 1013.0, 0, 0, 20.0, 0x3F)

    def _msg_local_position_ned(self) -> Any:
        t = self.telemetry
        return self.mav.local_position_ned_encode(self._boot_ms(), *t.position_ned, *t.velocity_ned)

    def _msg_sys_status(self) -> Any:
        t = self.telemetry
        return self.mav.sys_status_encode(0, 0, 0x3F, 250, t.voltage_mv, t.current_ca, t.remaining_pct,
                                          0, 0, 0, 0, 0, 0)

    def _msg_extended_sys_state(self) -> Any:
        return self.mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, self.telemetry.landed_state)

    def _msg_timesync(self) -> Any:
        return self.mav.timesync_encode(0, self._now_ns())

    def _msg_autopilot_version(self) -> Any:
        caps = mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | (
            mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if self.autopilot == PX4
            else mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        return self.mav.autopilot_version_encode(caps, 0x010E0000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 42)

    def _now_ns(self) -> int:
        return round(asyncio.get_running_loop().time() * 1e9) + 5_000_000_000  # the board's clock runs 5 s ahead

    # -- receiving --------------------------------------------------------------------------------------------

    async def _read_loop(self) -> None:
        while True:
            try:
                data = await self.endpoint.read(4096)
            except LinkClosed:
                return
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                self.received.append((asyncio.get_running_loop().time(), msg))
                if not self.knobs.silent:
                    self._answer(msg)

    def received_of(self, name: str) -> list[Any]:
        return [m for _, m in self.received if m.get_type() == name]

    def _answer(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            self._command(msg)
        elif kind == "PARAM_REQUEST_READ":
            self._param_read(msg)
        elif kind == "PARAM_SET":
            self._param_set(msg)
        elif kind == "PARAM_REQUEST_LIST":
            for index in range(len(self.params)):
                if index not in self.knobs.list_skip:
                    self._send_param(index)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self.send(self.mav.timesync_encode(self._now_ns(), msg.ts1))

    def _ack(self, msg: Any, result: int, progress: int = 0) -> None:
        self.send(self.mav.command_ack_encode(msg.command, result, progress, 0, msg.get_srcSystem(),
                                              msg.get_srcComponent()))

    def _command(self, msg: Any) -> None:
        cmd = msg.command
        if self.knobs.drop_first.get(cmd, 0) > 0:
            self.knobs.drop_first[cmd] -= 1
            return
        if cmd in self.knobs.refuse:
            self._ack(msg, self.knobs.refuse[cmd])
            return
        if cmd in self.knobs.in_progress:
            self._ack(msg, mavlink.MAV_RESULT_IN_PROGRESS, 50)
            loop = asyncio.get_running_loop()
            self._timers[f"ack{cmd}"] = loop.call_later(self.knobs.in_progress[cmd], self._execute, msg)
            return
        self._execute(msg)

    def _execute(self, msg: Any) -> None:
        cmd = msg.command
        result = mavlink.MAV_RESULT_ACCEPTED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1.0
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            self.base_mode = int(msg.param1) & ~mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            if self.autopilot == PX4:
                self.custom_mode = int(msg.param2) << 16 | int(msg.param3) << 24
            else:
                self.custom_mode = int(msg.param2)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            cls = mavlink.mavlink_map.get(int(msg.param1))
            if cls is None:
                result = mavlink.MAV_RESULT_DENIED
            else:
                self.set_rate(cls.msgname, 0.0 if msg.param2 < 0 else 1e6 / msg.param2 if msg.param2 > 0 else 1.0)
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            cls = mavlink.mavlink_map.get(int(msg.param1))
            if cls is None or not hasattr(self, f"_msg_{cls.msgname.lower()}"):
                result = mavlink.MAV_RESULT_DENIED
            else:
                self._ack(msg, result)
                self.send_now(cls.msgname)
                return
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self._ack(msg, result)

    # -- parameters -------------------------------------------------------------------------------------------

    def _float_field(self, value: float, ptype: int) -> float:
        fmt = _INT_FORMATS.get(ptype)
        if fmt is None:
            return float(value)
        if self.autopilot == PX4:  # bytewise: the integer's bytes in the float field
            return float(struct.unpack("<f", struct.pack(fmt, int(value)).ljust(4, b"\0"))[0])
        return float(int(value))

    def _from_float_field(self, raw: float, ptype: int) -> float:
        fmt = _INT_FORMATS.get(ptype)
        if fmt is None:
            return raw
        if self.autopilot == PX4:
            return float(struct.unpack(fmt, struct.pack("<f", raw)[: struct.calcsize(fmt)])[0])
        return float(int(raw)) if math.isfinite(raw) else 0.0

    def _send_param(self, index: int) -> None:
        name = list(self.params)[index]
        value, ptype = self.params[name]
        self.send(self.mav.param_value_encode(name.encode(), self._float_field(value, ptype), ptype,
                                              len(self.params), index))

    def _param_read(self, msg: Any) -> None:
        names = list(self.params)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._send_param(msg.param_index)
        elif msg.param_id in self.params:
            self._send_param(names.index(msg.param_id))

    def _param_set(self, msg: Any) -> None:
        if msg.param_id not in self.params:
            return  # PX4 and ArduPilot stay silent for an unknown name
        _, ptype = self.params[msg.param_id]
        if msg.param_id not in self.knobs.readonly:
            self.params[msg.param_id] = (self._from_float_field(msg.param_value, ptype), ptype)
        self._send_param(list(self.params).index(msg.param_id))


# -- a FlightLink wired to a FakeAutopilot on the virtual loop ---------------------------------------------------

def write_key(directory: Path, key: bytes, name: str = "mavlink.key") -> str:
    """A signing key file as the runtime wants it: ours, mode 0600, 64 hex digits."""
    path = directory / name
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return str(path)


UNIX_T0 = 1_750_000_000.0  # the virtual loop's t = 0 as a Unix time (for signing timestamps)


@dataclass
class Rig:
    clock: Any
    store: Any
    wire: Any
    fake: FakeAutopilot
    link: Any
    task: asyncio.Task[None]


@contextlib.asynccontextmanager
async def flight_rig(
    *,
    autopilot: int = PX4,
    rates: dict[str, float] | None = None,
    params: dict[str, tuple[float, int]] | None = None,
    fake_key: bytes | None = None,
    baud: int | None = None,
    **config: Any,
) -> AsyncIterator[Rig]:
    """A FakeAutopilot on the device end of a MemoryLink and a running FlightLink on the host end."""
    from aet_rt.config.devices import FlightBoardConfig
    from aet_rt.devices.flight_link import FlightLink
    from aet_rt.runtime.testing import VirtualClock
    from aet_rt.state import StateStore
    from aet_rt.transport import MemoryLink
    from protocols.mavlink import signing_timestamp

    clock = VirtualClock.current()
    store = StateStore()
    wire = await MemoryLink("flight_board", baud).open()
    fake = FakeAutopilot(wire.device, autopilot=autopilot, rates=rates, params=params, signing_key=fake_key,
                         signing_timestamp=signing_timestamp(UNIX_T0 + clock.now()))
    config.setdefault("outgoing", {"HEARTBEAT": 1.0})
    config.setdefault("message_intervals", {})
    cfg = FlightBoardConfig(link="memory:flight_board", baud=None, **config)

    async def connect() -> ByteStream:
        return wire.host

    link = FlightLink(cfg, store, clock, connect=connect, unix_time=lambda: UNIX_T0 + clock.now(),
                      command_timeout_s=0.2)
    try:
        async with fake:
            task = asyncio.create_task(link.run(), name="flight_link.run")
            try:
                yield Rig(clock, store, wire, fake, link, task)
            finally:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
    finally:
        await wire.close()

