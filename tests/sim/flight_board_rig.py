"""Test and bench helpers for the flight-board emulator: a bare airframe stepped on the clock, a small GCS.

``BareAirframe`` stands in for the sim's World (it steps a :class:`Quadrotor` at a fixed rate on the injected
clock); ``GroundStation`` is a minimal client on the host end of a link, speaking real bytes through its own
:class:`MavlinkCodec`.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from aet_rt.runtime.clock import Clock
from aet_rt.sim.ned import FloatArray
from aet_rt.sim.quadrotor import Quadrotor
from aet_rt.transport import ByteStream, LinkClosed
from protocols.mavlink import MavlinkCodec, SigningPolicy, dialect

D: Any = dialect


class BareAirframe:
    """A Quadrotor and its rotor inputs; :meth:`run` steps it at ``rate_hz`` on the clock."""

    def __init__(self, quad: Quadrotor | None = None, *, rate_hz: float = 1000.0) -> None:
        self.quad = quad or Quadrotor()
        self.rotor_commands = np.zeros(4)
        self.rate_hz = rate_hz

    def set_rotor_commands(self, commands: FloatArray) -> None:
        self.rotor_commands = np.asarray(commands, dtype=np.float64).copy()

    async def run(self, clock: Clock) -> None:
        dt = 1.0 / self.rate_hz
        start = clock.now()
        n = 0
        while True:
            n += 1
            await clock.sleep_until(start + n * dt)
            self.quad.step(dt, self.rotor_commands)


class GroundStation:
    """A minimal MAVLink client (system 255 by default) collecting everything it hears with its arrival time."""

    def __init__(
        self,
        link: ByteStream,
        clock: Clock,
        *,
        system: int = 255,
        component: int = D.MAV_COMP_ID_MISSIONPLANNER,
        signing: SigningPolicy | None = None,
    ) -> None:
        self.link = link
        self.clock = clock
        self.codec = MavlinkCodec(system, component, signing=signing)
        self.heard: list[tuple[float, Any]] = []
        self._arrived = asyncio.Event()

    async def run(self) -> None:
        while True:
            try:
                data = await self.link.read(4096)
            except LinkClosed:
                return
            now = self.clock.now()
            for msg in self.codec.feed(data):
                self.heard.append((now, msg))
            self._arrived.set()

    def send(self, msg: Any) -> None:
        self.link.write(self.codec.encode(msg))

    def of(self, name: str, since: float = -math.inf) -> list[Any]:
        return [m for t, m in self.heard if t >= since and m.get_type() == name]

    def times(self, name: str, since: float = -math.inf) -> list[float]:
        return [t for t, m in self.heard if t >= since and m.get_type() == name]

    def wait_for(
        self, name: str, match: Callable[[Any], bool] | None = None, timeout: float = 2.0
    ) -> asyncio.Task[Any]:
        """A task resolving to the first message ``name`` (matching) heard after this call; it raises
        TimeoutError after ``timeout`` s. Started at once, so a reply to a message sent next is not missed."""
        return asyncio.ensure_future(self._wait(len(self.heard), name, match, timeout))

    async def _wait(self, start: int, name: str, match: Callable[[Any], bool] | None, timeout: float) -> Any:
        async with self.clock.timeout(timeout):
            while True:
                for _, msg in self.heard[start:]:
                    if msg.get_type() == name and (match is None or match(msg)):
                        return msg
                start = len(self.heard)
                self._arrived.clear()
                await self._arrived.wait()

    async def command(self, command: int, *params: float, timeout: float = 1.0) -> int:
        """COMMAND_LONG to (1, 1); the COMMAND_ACK's result."""
        p = [*params, *[0.0] * (7 - len(params))]
        waiter = self.wait_for("COMMAND_ACK", lambda m: m.command == command, timeout)
        self.send(D.MAVLink_command_long_message(1, 1, command, 0, *p))
        ack = await waiter
        return int(ack.result)

    async def set_mode_px4(self, main: int, sub: int = 0) -> int:
        return await self.command(D.MAV_CMD_DO_SET_MODE, D.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    async def arm(self, arm: bool = True, force: bool = False) -> int:
        return await self.command(D.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0, 21196.0 if force else 0.0)


class BoardBench:
    """An autopilot on a MemoryLink with a bare airframe and a GCS, all running: ``async with BoardBench() as b``.

    Extra keyword arguments go to :class:`~aet_rt.sim.flight_board.autopilot.Autopilot`.
    """

    def __init__(self, clock: Clock, *, physics_hz: float = 500.0, gcs_signing: SigningPolicy | None = None,
                 name: str = "flight-board", tick: Any = None, **autopilot: Any) -> None:  # fmt: skip
        from aet_rt.sim.flight_board.autopilot import Autopilot
        from aet_rt.transport import MemoryLink

        self.clock = clock
        self.link = MemoryLink(name)
        self.airframe = BareAirframe(rate_hz=physics_hz)
        self.board = Autopilot(self.airframe, self.link.device, clock=clock, **autopilot)
        self.gcs = GroundStation(self.link.host, clock, signing=gcs_signing)
        self._tick = tick
        self._tasks: list[asyncio.Task[None]] = []

    async def __aenter__(self) -> BoardBench:
        await self.link.open()
        runs = (self.board.run(self._tick), self.airframe.run(self.clock), self.gcs.run())
        self._tasks = [asyncio.create_task(r) for r in runs]
        return self

    async def __aexit__(self, *exc: object) -> None:
        for task in self._tasks:
            task.cancel()
        results = await asyncio.gather(*self._tasks, return_exceptions=True)
        await self.link.close()
        for result in results:  # a task that died before the cancel is a failure the test must see
            if isinstance(result, Exception):
                raise result


class ServedBoard:
    """The emulator on ``udp:127.0.0.1:<free port>`` in a thread running its own asyncio loop on the real clock
    (for conformance tests with blocking clients: mavutil, MAVSDK). ``with ServedBoard() as served:``; the
    board's objects belong to that thread — observe it through MAVLink."""

    def __init__(self, *, physics: bool = False, wait_s: float = 10.0, **autopilot: Any) -> None:
        self.port = 0
        self.board: Any = None  # the Autopilot; read it only after the with-block (it lives on another thread)
        self._autopilot = autopilot
        self.error: BaseException | None = None
        self._physics = physics
        self._wait_s = wait_s
        self._ready = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Future[Any] | None = None
        self._thread = threading.Thread(target=lambda: asyncio.run(self._serve()), name="served-board")

    async def _serve(self) -> None:
        from aet_rt.runtime.clock import RealClock
        from aet_rt.sim.flight_board.autopilot import Autopilot
        from aet_rt.transport import UdpLink

        link = UdpLink(local=("127.0.0.1", 0))
        try:
            await link.open()
            self.port = link.local_address[1]
            self._loop = asyncio.get_running_loop()
            clock = RealClock()
            airframe = BareAirframe(rate_hz=500.0)
            self.board = Autopilot(airframe, link, clock=clock, **self._autopilot)
            runs = [self.board.run(_real_tick())]
            if self._physics:
                runs.append(airframe.run(clock))
            self._task = asyncio.gather(*runs)
            self._ready.set()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        except BaseException as exc:  # handed to the test thread
            self.error = exc
        finally:
            self._ready.set()
            await link.close()

    def __enter__(self) -> ServedBoard:
        self._thread.start()
        if not self._ready.wait(self._wait_s) or self.error is not None:
            raise RuntimeError(f"emulator did not start: {self.error!r}")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._loop is not None and self._task is not None:
            self._loop.call_soon_threadsafe(self._task.cancel)
        self._thread.join(self._wait_s)
        if self.error is not None:
            raise RuntimeError(f"emulator failed: {self.error!r}")


def _real_tick() -> Any:
    """A 1 kHz timerfd tick where the platform has one (Linux), else None (the board sleeps on the clock)."""
    from aet_rt.runtime.errors import TickSourceError
    from aet_rt.runtime.ticks import TimerfdTick

    try:
        return TimerfdTick(1e-3)
    except (TickSourceError, OSError):
        return None
