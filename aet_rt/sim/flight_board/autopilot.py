"""A MAVLink 2 flight-board emulator (PX4-flavoured; ArduPilot mode table with ``Flavour.ARDUPILOT``).

It speaks real bytes over any :class:`~aet_rt.transport.ByteStream`: HEARTBEAT and telemetry streams at
requested intervals, the parameter, command, mission-count and TIMESYNC protocols, signing, and offboard
set-points that fly its own cascade (:mod:`aet_rt.sim.flight_board.flight`) on an :class:`Airframe`'s motors.
Time is the injected clock's, counted from :meth:`Autopilot.run`'s start (``time_boot_ms``).

    board = Autopilot(world, link.device, clock=VirtualClock.current())   # world: .quad, .set_rotor_commands
    odometry = OdometryEmulator(world, odometry_link.device, clock=clock)
    tasks = [asyncio.create_task(board.run()), asyncio.create_task(odometry.run(boot_s=clock.now()))]

Set-point axes are taken one by one, as PX4 does (an ignore bit per axis of type_mask). Deviations from PX4 worth
knowing: an acceleration beside a position/velocity target is not fed forward. OFFBOARD is accepted as PX4's
commander does (one set-point within COM_OF_LOSS_T); ``offboard_warmup_s`` > 0 asks for that long a > 2 Hz stream
first, as PX4's documentation tells companions to send.
"""

from __future__ import annotations

import asyncio
import contextlib
import random
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from aet_rt.runtime.clock import Clock
from aet_rt.runtime.ticks import TickSource
from aet_rt.sim.flight_board.ardupilot import ARDUPILOT_PARAMS
from aet_rt.sim.flight_board.commands import handle_command
from aet_rt.sim.flight_board.flight import OFFBOARD_WARMUP_S, TICK_HZ, Airframe, FlightCore, RefusalReason
from aet_rt.sim.flight_board.links import BoardLink, forward_to, raw_frame
from aet_rt.sim.flight_board.modes import BoardMode, Flavour, ModeTable
from aet_rt.sim.flight_board.params import PX4_PARAMS, ParamError, ParamStore
from aet_rt.sim.flight_board.setpoints import IgnoredSetpointError, attitude_target, position_target
from aet_rt.sim.flight_board.streams import Streams, message_name
from aet_rt.sim.flight_board.telemetry import DEFAULT_INTERVALS, BoardInfo, Telemetry
from aet_rt.transport import ByteStream, LinkClosed
from aet_rt.transport.memory import MemoryEndpoint
from protocols.mavlink import MavlinkCodec, SigningPolicy, dialect

D: Any = dialect
LATE_TICK_S = 0.005  # a tick this late is skipped (counted), never caught up

__all__ = ["Airframe", "Autopilot", "AutopilotConfig", "BoardFaults", "BoardMode", "Flavour"]


@dataclass(frozen=True, slots=True)
class AutopilotConfig:
    system_id: int = 1
    component_id: int = D.MAV_COMP_ID_AUTOPILOT1
    flavour: Flavour = Flavour.PX4
    seed: int = 0
    mass_kg: float | None = None  # what the board's position loop assumes (default: the airframe's)
    offboard_warmup_s: float = OFFBOARD_WARMUP_S  # 0: PX4's own recency-only check; > 0: a stricter stream check


@dataclass(slots=True)
class BoardFaults:
    """Faults the board injects into its own output; mutable while it runs."""

    heartbeats_stopped: bool = False
    output_lost: bool = False  # link loss: nothing leaves the board
    input_lost: bool = False  # nothing the board receives is processed
    drop_fraction: float = 0.0  # of outgoing frames, drawn from ``rng``
    delay_s: float = 0.0  # fixed latency of every outgoing frame
    rng: random.Random = field(default_factory=lambda: random.Random(0))
    dropped: int = 0


@dataclass(slots=True)
class BoardCounters:
    sent: int = 0
    received: int = 0
    ignored_not_for_us: int = 0
    bad_setpoints: int = 0
    bad_messages: int = 0
    refused_params: int = 0
    skipped_ticks: int = 0


class Autopilot:
    """The emulated flight board on its MAVLink links (see the module docstring and
    :mod:`~aet_rt.sim.flight_board.links`): ``link`` is the first (TELEM1, the companion); :meth:`add_link` adds
    more (a ground station's), each with its own streams, routed as a real autopilot routes."""

    def __init__(
        self,
        airframe: Airframe,
        link: ByteStream,
        *,
        clock: Clock,
        config: AutopilotConfig | None = None,
        signing: SigningPolicy | None = None,
    ) -> None:
        self.config = config or AutopilotConfig()
        self.clock = clock
        flavour = self.config.flavour
        specs = PX4_PARAMS if flavour is Flavour.PX4 else ARDUPILOT_PARAMS
        self.params = ParamStore(specs, flavour=flavour)
        self.core = FlightCore(
            airframe,
            self.params,
            mass_kg=self.config.mass_kg,
            offboard_warmup_s=self.config.offboard_warmup_s,
            flavour=flavour,
        )
        self.modes = ModeTable(self.config.flavour)
        autopilot = D.MAV_AUTOPILOT_PX4 if self.config.flavour is Flavour.PX4 else D.MAV_AUTOPILOT_ARDUPILOTMEGA
        rng = np.random.default_rng(self.config.seed)
        self.telemetry = Telemetry(self.core, self.modes, BoardInfo(autopilot=autopilot), rng)
        self._streamable = {n for n in DEFAULT_INTERVALS if self.telemetry.can_build(n)}
        self.links: list[BoardLink] = []
        self.primary = self.add_link(link, "telem1", signing=signing)
        self._current = self.primary  # the link whose message is being handled: replies go back on it
        self.faults = BoardFaults(rng=random.Random(self.config.seed))
        self.counters = BoardCounters()
        self.refusals: list[RefusalReason] = []
        self.commands_seen: list[tuple[int, int]] = []
        self.after_ack: list[Any] = []  # replies a command handler produced, sent after its COMMAND_ACK
        self._boot: float | None = None

    def add_link(self, link: ByteStream, name: str, *, signing: SigningPolicy | None = None) -> BoardLink:
        """Serve another MAVLink link (before :meth:`run`): default stream intervals, its own sequence numbers."""
        ids = (self.config.system_id, self.config.component_id)
        board_link = BoardLink.make(name, link, ids, Streams(DEFAULT_INTERVALS, self._streamable), signing)
        self.links.append(board_link)
        return board_link

    # The primary link's parts, for the users that know only one link (tests, aet-hil's status, the sim).
    @property
    def link(self) -> ByteStream:
        return self.primary.stream

    @property
    def codec(self) -> MavlinkCodec:
        return self.primary.codec

    @property
    def streams(self) -> Streams:
        """The intervals of the link being served (a command's sender), else the first link's."""
        return self._current.streams

    # -- time and output --------------------------------------------------------------------------------------

    @property
    def boot_s(self) -> float | None:
        """Clock time of boot (None before :meth:`run`): share it with the odometry emulator's time_usec."""
        return self._boot

    def now(self) -> float:
        """Seconds since boot (the run's start) on the injected clock."""
        return 0.0 if self._boot is None else self.clock.now() - self._boot

    def send(self, msg: Any) -> None:
        """Encode and write one message on the link being served (a reply goes back to its sender)."""
        self.send_on(self._current, msg)

    def send_on(self, link: BoardLink, msg: Any) -> None:
        """Encode and write one message on ``link``, through the output faults."""
        f = self.faults
        if f.output_lost or not link.stream.is_open:
            return
        frame = link.codec.encode(msg)
        self._emit(link, frame)

    def _emit(self, link: BoardLink, frame: bytes) -> None:
        f = self.faults
        if f.drop_fraction > 0.0 and f.rng.random() < f.drop_fraction:
            f.dropped += 1
            return
        self.counters.sent += 1
        link.counters.sent += 1
        if f.delay_s > 0.0:
            asyncio.get_running_loop().call_later(f.delay_s, link.write, frame)
        else:
            link.write(frame)

    def send_once(self, msgid: int) -> bool:
        """REQUEST_MESSAGE: send one right after the command's ACK; False if the board has no such message."""
        name = message_name(msgid)
        msg = None if name is None else self.telemetry.build(name, self.now())
        if msg is None:
            return False
        self.after_ack.append(msg)
        return True

    def set_mode(self, mode: BoardMode) -> RefusalReason | None:
        return self.core.set_mode(mode, self.now())

    # -- tasks --------------------------------------------------------------------------------------------------

    async def run(self, tick: TickSource | None = None) -> None:
        """Serve until cancelled (or the link closes): the receive loop and the 1 kHz master tick.

        Without ``tick`` the master tick sleeps on the clock (exact on virtual time); on a real loop pass a
        ``TimerfdTick(1e-3)``, since asyncio's timers round to whole milliseconds.
        """
        self._boot = self.clock.now()
        async with asyncio.TaskGroup() as group:
            receiver = group.create_task(self._receive(self.primary), name="autopilot-rx")
            # a ground station's link closing does not stop the board; the first link's does
            others = [group.create_task(self._receive(o), name=f"autopilot-rx-{o.name}") for o in self.links[1:]]
            beat = self._tick_loop() if tick is None else self._ticked(tick)
            rest = [*others, group.create_task(beat, name="autopilot-tick")]
            receiver.add_done_callback(lambda _: [task.cancel() for task in rest])

    async def _ticked(self, tick: TickSource) -> None:
        assert self._boot is not None
        loop = asyncio.get_running_loop()
        failed: asyncio.Future[None] = loop.create_future()

        def on_tick(index: int, expirations: int) -> None:
            self.counters.skipped_ticks += expirations - 1
            try:
                self._tick(index)
            except Exception as exc:  # surfaced in run(), not lost in the loop's exception handler
                if not failed.done():
                    failed.set_exception(exc)

        tick.start(loop, self._boot, on_tick)
        try:
            await failed
        finally:
            tick.stop()

    async def _tick_loop(self) -> None:
        assert self._boot is not None
        n = 0
        while True:
            due = self._boot + n / TICK_HZ
            await self.clock.sleep_until(due)
            late = self.clock.now() - due
            if late > LATE_TICK_S:
                skip = int(late * TICK_HZ)
                self.counters.skipped_ticks += skip
                n += skip
            self._tick(n)
            n += 1

    def _tick(self, n: int) -> None:
        now = self.now()
        self.core.tick(n, now)
        built: dict[str, Any] = {}  # one message per tick, encoded per link (each its own sequence)
        for link in self.links:
            for name in link.streams.due(now):
                if name == "HEARTBEAT" and self.faults.heartbeats_stopped:
                    continue
                msg = built.get(name)
                if msg is None:
                    msg = built[name] = self.telemetry.build(name, now)
                self.send_on(link, msg)
            if link.param_queue and n % 2 == 0:  # paced: 500 PARAM_VALUE/s per link
                self._current = link
                self._send_param(link.param_queue.pop(0))
        self._current = self.primary

    async def _receive(self, link: BoardLink) -> None:
        def heard(data: bytes) -> None:
            self._heard(link, data)

        if isinstance(link.stream, MemoryEndpoint):  # bytes handed over at their arrival instant: no task wake-up
            with contextlib.suppress(LinkClosed):
                await link.stream.deliver_to(heard)
            return
        while True:
            try:
                data = await link.stream.read(4096)
            except LinkClosed:
                return
            heard(data)

    def _heard(self, link: BoardLink, data: bytes) -> None:
        if self.faults.input_lost:
            return
        routed = len(self.links) > 1
        for msg in link.codec.feed(data):
            self.counters.received += 1
            link.counters.received += 1
            if routed:
                self._route(link, msg)
            self._current = link
            try:
                self._dispatch(msg)
            finally:
                self._current = self.primary

    def _route(self, link: BoardLink, msg: Any) -> None:
        link.seen.add((int(msg.get_srcSystem()), int(msg.get_srcComponent())))
        targets = forward_to(self.links, link, msg, (self.config.system_id, self.config.component_id))
        if targets and not self.faults.output_lost:
            frame = raw_frame(msg)
            for other in targets:
                other.counters.forwarded_out += 1
                other.write(frame)

    # -- incoming messages -----------------------------------------------------------------------------------

    def _for_us(self, msg: Any) -> bool:
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        ours = system in (0, self.config.system_id) and component in (0, self.config.component_id)
        if not ours:
            self.counters.ignored_not_for_us += 1
        return bool(ours)

    def _dispatch(self, msg: Any) -> None:
        handler = _DISPATCH.get(msg.get_type())
        if handler is not None and self._for_us(msg):
            try:
                handler(self, msg)
            except (ValueError, OverflowError):  # a field no handler could use (NaN where an integer belongs)
                self.counters.bad_messages += 1

    def _on_command(self, msg: Any) -> None:
        handle_command(self, msg)

    def _on_set_mode(self, msg: Any) -> None:
        custom = msg.base_mode & D.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        mode = self.modes.from_custom_mode(int(msg.custom_mode)) if custom else None
        refusal = RefusalReason.NO_MODE if mode is None else self.set_mode(mode)
        result = D.MAV_RESULT_ACCEPTED if refusal is None else D.MAV_RESULT_TEMPORARILY_REJECTED
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        self.send(D.MAVLink_command_ack_message(D.MAV_CMD_DO_SET_MODE, result, 0, 0, *src))

    def _on_setpoint(self, msg: Any) -> None:
        try:
            if msg.get_type() == "SET_ATTITUDE_TARGET":
                setpoint: Any = attitude_target(msg)
            else:
                setpoint = position_target(msg)
                if setpoint.position is not None:
                    setpoint = _shifted(setpoint, self.telemetry.origin)
        except (IgnoredSetpointError, ValueError):
            self.counters.bad_setpoints += 1
            return
        self.core.offer_setpoint(setpoint, self.now())

    def _on_param_list(self, msg: Any) -> None:
        self._current.param_queue = list(range(len(self.params)))

    def _on_param_read(self, msg: Any) -> None:
        index = int(msg.param_index)
        if index < 0:
            found = self.params.index_of(str(msg.param_id))
            index = -1 if found is None else found
        if 0 <= index < len(self.params):
            self._send_param(index)

    def _on_param_set(self, msg: Any) -> None:
        name = str(msg.param_id)
        index = self.params.index_of(name)
        if index is None:
            self.counters.refused_params += 1
            return
        try:
            self.params.set(name, self.params.from_wire(float(msg.param_value), int(msg.param_type)), msg.param_type)
            self.core.apply_params()
        except ParamError:
            self.counters.refused_params += 1
        self._send_param(index)  # the echo carries the value in force, changed or not

    def _send_param(self, index: int) -> None:
        spec = self.params.spec(index)
        value = self.params.wire_value(index)
        self.send(D.MAVLink_param_value_message(spec.name.encode(), value, int(spec.type), len(self.params), index))

    def _on_mission_request_list(self, msg: Any) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        self.send(D.MAVLink_mission_count_message(*src, 0, int(getattr(msg, "mission_type", 0))))

    def _on_mission_clear(self, msg: Any) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = int(getattr(msg, "mission_type", 0))
        self.send(D.MAVLink_mission_ack_message(*src, D.MAV_MISSION_ACCEPTED, mission_type))

    def _on_mission_count(self, msg: Any) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = int(getattr(msg, "mission_type", 0))
        self.send(D.MAVLink_mission_ack_message(*src, D.MAV_MISSION_UNSUPPORTED, mission_type))

    def _on_timesync(self, msg: Any) -> None:
        if int(msg.tc1) == 0:
            self.send(D.MAVLink_timesync_message(round(self.now() * 1e9), int(msg.ts1)))


def _shifted(setpoint: Any, origin: np.ndarray[Any, Any]) -> Any:
    """A local-NED position set-point (origin-relative) as a world position."""
    return replace(setpoint, position=setpoint.position + origin)


_DISPATCH = {
    "COMMAND_LONG": Autopilot._on_command,
    "COMMAND_INT": Autopilot._on_command,
    "SET_MODE": Autopilot._on_set_mode,
    "SET_ATTITUDE_TARGET": Autopilot._on_setpoint,
    "SET_POSITION_TARGET_LOCAL_NED": Autopilot._on_setpoint,
    "PARAM_REQUEST_LIST": Autopilot._on_param_list,
    "PARAM_REQUEST_READ": Autopilot._on_param_read,
    "PARAM_SET": Autopilot._on_param_set,
    "MISSION_REQUEST_LIST": Autopilot._on_mission_request_list,
    "MISSION_CLEAR_ALL": Autopilot._on_mission_clear,
    "MISSION_COUNT": Autopilot._on_mission_count,
    "TIMESYNC": Autopilot._on_timesync,
}
