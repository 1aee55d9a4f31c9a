"""FlightLink: the MAVLink 2 link to the flight board (heartbeats, telemetry, setpoints, commands, parameters).

    link = FlightLink(config.devices.flight_board, store, clock, unix_time=...)
    task = asyncio.create_task(link.run())          # never raises; cancel it to stop
    link.send_attitude_target(q_enu_flu, None, 0.55)  # from a synchronous scheduler task: encode + write
    result = await link.arm()                        # FlightCommandResult: outcomes are data

Every fault is data: the ``health`` field of the state (counters, state, last error); ``run()`` lets no
exception out and reconnects with bounded backoff when the link closes.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import Counter
from collections.abc import Awaitable, Callable, Sequence
from typing import Any

from aet_rt.config.devices import FlightBoardConfig
from aet_rt.devices import flight_telemetry as telem
from aet_rt.devices.flight_commands import (
    CommandClient,
    FlightCommandResult,
)
from aet_rt.devices.flight_health import LinkHealth, PinCounts
from aet_rt.devices.flight_modes import MAV_AUTOPILOT_ARDUPILOTMEGA, FlightMode, is_mode
from aet_rt.devices.flight_ops import FlightOperations
from aet_rt.devices.flight_param_client import ParamClient
from aet_rt.devices.flight_params import ParamEncoding
from aet_rt.devices.flight_setpoints import SetpointStream, attitude_target, position_target
from aet_rt.devices.flight_timesync import TimesyncEstimator
from aet_rt.devices.signing import LinkSigning, link_signing
from aet_rt.runtime import Clock
from aet_rt.state import Fields, FlightBoardStatus, Stamped, StateStore
from aet_rt.transport import AdmittingStream, ByteStream, LinkClosed, open_link, receive
from protocols.mavlink import MavlinkCodec, build_message

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
CAP_PARAM_ENCODE_BYTEWISE = 16
CAP_PARAM_ENCODE_C_CAST = 131072
READ_SIZE = 4096

Connect = Callable[[], Awaitable[ByteStream]]


class FlightLink(FlightOperations):
    """Driver of the flight board's MAVLink link; one instance owns the link and its codec."""

    def __init__(
        self,
        config: FlightBoardConfig,
        store: StateStore,
        clock: Clock,
        *,
        name: str = "flight_board",
        connect: Connect | None = None,
        unix_time: Callable[[], float] | None = None,
        signing: LinkSigning | None = None,
        reconnect_backoff_s: tuple[float, float] = (0.1, 5.0),
        max_reconnects: int | None = None,
        command_timeout_s: float = 0.5,
        command_retries: int = 3,
    ) -> None:
        self.config = config
        self.name = name
        self._clock = clock
        self._connect = connect or (lambda: open_link(config.transport_link))
        self._backoff = reconnect_backoff_s
        self._max_reconnects = max_reconnects
        self.own = (config.system_id, config.component_id)
        self.target = (config.target_system, config.target_component)
        self.counters: Counter[str] = Counter()
        self.signing = link_signing(config.signing, name, unix_time, signing)
        self.codec = MavlinkCodec(*self.own, signing=self.signing.policy if self.signing is not None else None)
        self.pins = PinCounts(self.counters)
        self._pub = store.claim(name, [Fields.UAV_ATTITUDE, Fields.UAV_IMU, Fields.FLIGHT_BOARD, Fields.health(name)])
        self.health = LinkHealth(name, self._pub, self.codec.counters, self.counters, config.heartbeat_timeout_s)
        self.commands = CommandClient(self._send, clock, self.counters)
        self.params = ParamClient(self._send, clock, self.counters)
        self.params.target = self.target
        self.timesync = TimesyncEstimator()
        self.setpoints = SetpointStream()
        self._command_timeout = command_timeout_s
        self._command_retries = command_retries
        self._link: ByteStream | None = None
        self._t0 = clock.now()
        self.board: telem.BoardHeartbeat | None = None
        self.local_position: Stamped[telem.LocalPosition | None] = Stamped(None)
        self.battery: Stamped[telem.Battery | None] = Stamped(None)
        self.landed_state: Stamped[telem.LandedState] = Stamped(telem.LandedState.UNDEFINED)
        self.autopilot_version: Any = None
        self.interval_results: dict[str, FlightCommandResult] = {}
        self._imu_types = set(telem.IMU_MESSAGES) & set(config.message_intervals) or set(telem.IMU_MESSAGES)
        self._have_quaternion = False
        self._starved = False
        self._configure = asyncio.Event()
        self._waiters: dict[str, list[asyncio.Future[Any]]] = {}
        self._handlers: dict[str, Callable[[Any, float], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "ATTITUDE_QUATERNION": self._on_attitude_quaternion,
            "ATTITUDE": self._on_attitude,
            "LOCAL_POSITION_NED": self._on_local_position,
            "SYS_STATUS": self._on_sys_status,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
            "COMMAND_ACK": self._on_command_ack,
            "PARAM_VALUE": self._on_param_value,
            "TIMESYNC": self._on_timesync,
            "AUTOPILOT_VERSION": self._on_autopilot_version,
            **{name: self._on_imu for name in self._imu_types},
        }

    # -- life cycle -------------------------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self._link is not None and self._link.is_open

    async def run(self) -> None:
        """Connect, serve, reconnect; returns only after ``max_reconnects`` failed attempts. Cancel to stop."""
        watchdog = asyncio.create_task(self._watchdog(), name=f"{self.name}.watchdog")
        try:
            failures = 0
            while True:
                if await self._serve_once():
                    failures = 0
                failures += 1
                if self._max_reconnects is not None and failures > self._max_reconnects:
                    self.health.fail(self._clock.now(), "gave up reconnecting")
                    return
                self.counters["reconnects"] += 1
                await self._clock.sleep(min(self._backoff[0] * 2 ** (failures - 1), self._backoff[1]))
        finally:
            watchdog.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watchdog
            if self.signing is not None:
                self.signing.save(self.codec.signing_timestamp)

    async def _serve_once(self) -> bool:
        """One connection: True if the board was heard on it (the backoff restarts), False otherwise."""
        try:
            link = await self._connect()
        except Exception as exc:  # OpenFailed, OSError, SpecError: all are data here
            self.health.fail(self._clock.now(), f"open: {exc}")
            return False
        frames_before = self.codec.counters.frames
        try:
            reason = await self._session(link)
            self.health.fail(self._clock.now(), f"link closed: {reason}")
        except Exception as exc:
            self.counters["internal_errors"] += 1
            self.health.fail(self._clock.now(), f"internal: {exc!r}")
        finally:
            self._link = None
            self.pins.detach()
            with contextlib.suppress(Exception):
                await link.close()
        return self.codec.counters.frames > frames_before  # a link that opens and dies at once keeps backing off

    async def _session(self, link: ByteStream) -> str:
        self._link = link
        self.pins.attach(link)
        if self.signing is not None and isinstance(link, AdmittingStream):
            link.admit_with(self.codec.admits)  # a new UDP sender pins only with a frame signed with our key
        self._configure.set()
        tasks = [asyncio.create_task(self._configure_loop(), name=f"{self.name}.configure")]
        for msg_name, rate in self.config.outgoing.items():
            if rate > 0:
                tasks.append(asyncio.create_task(self._periodic(msg_name, rate), name=f"{self.name}.{msg_name}"))
        try:
            return await self._read_loop(link)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    async def _read_loop(self, link: ByteStream) -> str:
        try:
            return await receive(link, self._on_bytes, READ_SIZE)
        except OSError as exc:
            return repr(exc)

    def _on_bytes(self, data: bytes) -> None:
        now = self._clock.now()
        for msg in self.codec.feed(data):
            self._dispatch(msg, now)

    # -- sending ----------------------------------------------------------------------------------------------

    def _send(self, msg: Any) -> bool:
        """Encode and write one message now; False (and counted) if the link is down."""
        link = self._link
        if link is None:
            self.counters["tx_link_down"] += 1
            return False
        frame = self.codec.encode(msg)
        try:
            link.write(frame)
        except (LinkClosed, OSError) as exc:
            self.counters["tx_errors"] += 1
            self.health.note_error(f"write: {exc}")
            return False
        return True

    def _time_boot_ms(self) -> int:
        return int((self._clock.now() - self._t0) * 1000)

    def send_attitude_target(
        self,
        quaternion: Sequence[float] | None,
        body_rates: Sequence[float] | None = None,
        thrust: float | None = None,
    ) -> bool:
        """SET_ATTITUDE_TARGET now (FLU→ENU quaternion w,x,y,z; FLU rates rad/s; thrust 0..1). Non-blocking.

        Raises :class:`~aet_rt.devices.flight_setpoints.SetpointError` for values that cannot be sent.
        """
        msg = attitude_target(self.target, self._time_boot_ms(), quaternion, body_rates, thrust)
        return self._send_setpoint(msg)

    def send_position_target(
        self,
        position: Sequence[float] | None = None,
        velocity: Sequence[float] | None = None,
        acceleration: Sequence[float] | None = None,
        yaw: float | None = None,
        yaw_rate: float | None = None,
    ) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED now from world-ENU values (see :func:`position_target`). Non-blocking."""
        msg = position_target(self.target, self._time_boot_ms(), position, velocity, acceleration, yaw, yaw_rate)
        return self._send_setpoint(msg)

    def _send_setpoint(self, msg: Any) -> bool:
        sent = self._send(msg)
        if sent:
            self.setpoints.record(self._clock.now())
        return sent

    async def _periodic(self, msg_name: str, rate_hz: float) -> None:
        period = 1.0 / rate_hz
        build = {"HEARTBEAT": self._heartbeat_msg, "TIMESYNC": self._timesync_request}.get(msg_name)
        if build is None:
            self.health.note_error(f"outgoing {msg_name}: not a message this link generates")
            return
        due = self._clock.now()
        while True:
            try:
                self._send(build())
            except Exception as exc:  # an encode fault must not silently end the heartbeat
                self._internal_error(f"{msg_name}: {exc!r}")
            due += period
            await self._clock.sleep_until(max(due, self._clock.now()))

    def _heartbeat_msg(self) -> Any:
        return build_message("HEARTBEAT", type=MAV_TYPE_ONBOARD_CONTROLLER, autopilot=MAV_AUTOPILOT_INVALID,
                             base_mode=0, custom_mode=0, system_status=MAV_STATE_ACTIVE, mavlink_version=3)

    def _now_ns(self) -> int:
        return round(self._clock.now() * 1e9)

    def _timesync_request(self) -> Any:
        tc1, ts1 = self.timesync.request(self._now_ns())
        return build_message("TIMESYNC", tc1=tc1, ts1=ts1)

    # -- receiving --------------------------------------------------------------------------------------------

    def _from_board(self, msg: Any) -> bool:
        return bool(msg.get_srcSystem() == self.target[0] and self.target[1] in (0, msg.get_srcComponent()))

    def _dispatch(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if not self._from_board(msg):
            self.counters["frames_other_sources"] += 1
            return
        handler = self._handlers.get(kind)
        try:
            if handler is not None:
                handler(msg, now)
            for fut in self._waiters.pop(kind, []):
                if not fut.done():
                    fut.set_result(msg)
        except Exception as exc:  # a value the state refuses (e.g. a non-unit quaternion) is a fault, not a crash
            self.counters["bad_values"] += 1
            self.health.note_error(f"{kind}: {exc}")

    def _on_heartbeat(self, msg: Any, now: float) -> None:
        hb = telem.heartbeat(msg)
        if self.board is None or hb.autopilot != self.board.autopilot:
            self.params.encoding = (
                ParamEncoding.C_CAST if hb.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA else ParamEncoding.BYTEWISE
            )
        self.board = hb
        if self.health.heartbeat(now):
            self._configure.set()  # the board came back (maybe rebooted): its message intervals are gone
        self._pub.publish(Fields.FLIGHT_BOARD, FlightBoardStatus(hb.armed, hb.mode, now), now)

    def _on_attitude_quaternion(self, msg: Any, now: float) -> None:
        self._have_quaternion = True
        attitude = telem.attitude_from_quaternion(msg)
        if attitude is None:  # the board's estimate is not a rotation: the last good one is no longer true
            self.counters["bad_values"] += 1
            self.health.note_error("ATTITUDE_QUATERNION: not a unit quaternion")
            self._pub.invalidate(Fields.UAV_ATTITUDE)
            return
        self._pub.publish(Fields.UAV_ATTITUDE, attitude, now)

    def _on_attitude(self, msg: Any, now: float) -> None:
        if self._have_quaternion:
            return  # ATTITUDE_QUATERNION is the source when both stream
        attitude = telem.attitude_from_euler(msg)
        if attitude is not None:
            self._pub.publish(Fields.UAV_ATTITUDE, attitude, now)

    def _on_imu(self, msg: Any, now: float) -> None:
        self._pub.publish(Fields.UAV_IMU, telem.IMU_MESSAGES[msg.get_type()](msg), now)

    def _on_local_position(self, msg: Any, now: float) -> None:
        self.local_position = Stamped(telem.local_position(msg), now, True)

    def _on_sys_status(self, msg: Any, now: float) -> None:
        self.battery = Stamped(telem.battery(msg), now, True)

    def _on_extended_sys_state(self, msg: Any, now: float) -> None:
        self.landed_state = Stamped(telem.landed_state(msg), now, True)

    def _on_command_ack(self, msg: Any, now: float) -> None:
        self.commands.on_ack(msg, (msg.get_srcSystem(), msg.get_srcComponent()), self.own)

    def _on_param_value(self, msg: Any, now: float) -> None:
        self.params.on_param_value(msg)

    def _on_timesync(self, msg: Any, now: float) -> None:
        now_ns = self._now_ns()
        if msg.tc1 == 0:
            tc1, ts1 = self.timesync.answer(now_ns, int(msg.ts1))
            self._send(build_message("TIMESYNC", tc1=tc1, ts1=ts1))
        else:
            self.timesync.on_answer(int(msg.tc1), int(msg.ts1), now_ns)

    def _on_autopilot_version(self, msg: Any, now: float) -> None:
        self.autopilot_version = msg
        caps = int(msg.capabilities)
        if caps & CAP_PARAM_ENCODE_C_CAST:
            self.params.encoding = ParamEncoding.C_CAST
        elif caps & CAP_PARAM_ENCODE_BYTEWISE:
            self.params.encoding = ParamEncoding.BYTEWISE

    async def _watchdog(self) -> None:
        period = min(0.1, self.config.heartbeat_timeout_s / 5)
        while True:
            now = self._clock.now()
            try:
                self._watch_offboard_stream(now)
                self._keep_signing_state(now)
                if self.health.evaluate(now, self.connected) == "lost":
                    self._pub.invalidate(Fields.FLIGHT_BOARD)
            except Exception as exc:
                self._internal_error(f"watchdog: {exc!r}")
            await self._clock.sleep(period)

    def _watch_offboard_stream(self, now: float) -> None:
        """In OFFBOARD/GUIDED the setpoint stream is what keeps the board there: count each time it falters."""
        board = self.board
        offboard = board is not None and is_mode(FlightMode.OFFBOARD, board.autopilot, board.base_mode,
                                                 board.custom_mode)
        starved = offboard and not self.setpoints.streaming(now)
        if starved and not self._starved:
            self.counters["offboard_stream_gaps"] += 1
            self.health.note_error("in offboard with setpoints at or below 2 Hz")
        self._starved = starved

    def _keep_signing_state(self, now: float) -> None:
        self.pins.update()
        if self.signing is not None:
            self.signing.tick(now, self.codec.signing_timestamp)
            self.counters["signing_state_errors"] = self.signing.save_errors
            if self.signing.last_error is not None:
                self.health.note_error(self.signing.last_error)
                self.signing.last_error = None

    async def _configure_loop(self) -> None:
        while True:
            await self._configure.wait()
            self._configure.clear()
            while self.board is None:
                await self._clock.sleep(0.05)
            try:
                await self.request_intervals()
            except Exception as exc:
                self._internal_error(f"configure: {exc!r}")

    def _internal_error(self, text: str) -> None:
        self.counters["internal_errors"] += 1
        self.health.note_error(f"internal: {text}")

    @property
    def heartbeat_age(self) -> float:
        return self.health.age(self._clock.now())
