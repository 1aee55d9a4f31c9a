"""The operator's local command interface: JSON lines over TCP on 127.0.0.1 (``aet-run --command-port N``).

One command per line, one JSON reply per line (the schema is in :mod:`aet_rt.control.commands`). A command is
validated twice — its form by the schema, its effect by the vehicle (mode machine, limits, IK) — and a refused
command changes nothing. Try it with ``nc 127.0.0.1 N`` and ``{"cmd": "status"}``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math

import numpy as np

from aet_rt.app.daemon import Daemon
from aet_rt.control.commands import (
    ArmModeCommand,
    Command,
    CommandError,
    DiskAttitudeCommand,
    ModeCommand,
    ShapeCommand,
    StatusCommand,
    TipPoseCommand,
    WaypointsCommand,
    parse_command,
    reply_error,
    reply_ok,
)
from aet_rt.control.modes import Event, EventKind, Refusal
from aet_rt.control.uav import UavSetpoint
from aet_rt.devices.flight_modes import FlightMode
from aet_rt.estimation.attitude_model import rotation_matrix
from aet_rt.kinematics.shape import ArmShape
from aet_rt.transport import LinkClosed
from aet_rt.transport.net import TcpLink, TcpListener

_MODE_EVENTS = {"arm": EventKind.ARM, "disarm": EventKind.DISARM, "takeoff": EventKind.TAKEOFF,
                "hold": EventKind.HOLD, "track": EventKind.TRACK, "land": EventKind.LAND}
_ARM_EVENTS = {"active": EventKind.ARM_ACTIVE, "attitude_hold": EventKind.ARM_ATTITUDE_HOLD,
               "relax": EventKind.ARM_RELAX}


class OperatorInterface:
    def __init__(self, daemon: Daemon, port: int) -> None:
        self.daemon = daemon
        self.listener = TcpListener("127.0.0.1", port)
        self._waypoints: asyncio.Task[None] | None = None
        self._offboard: asyncio.Task[None] | None = None

    async def serve(self) -> None:
        await self.listener.open()
        self.daemon.log.write(f"operator interface on tcp://127.0.0.1:{self.listener.address[1]}")
        clients: set[asyncio.Task[None]] = set()
        try:
            while True:
                link = await self.listener.accept()
                task = asyncio.create_task(self._client(link))
                clients.add(task)
                task.add_done_callback(clients.discard)
        finally:
            for task in clients:
                task.cancel()
            await asyncio.gather(*clients, return_exceptions=True)
            for side in (self._waypoints, self._offboard):
                if side is not None:
                    side.cancel()
            await self.listener.close()

    async def _client(self, link: TcpLink) -> None:
        buffer = b""
        try:
            while True:
                buffer += await link.read()
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    if line.strip():
                        link.write(await self.execute(line))
                if len(buffer) > 64 * 1024:
                    link.write(reply_error("line too long (64 KiB max)"))
                    buffer = b""
        except LinkClosed:
            pass
        finally:
            with contextlib.suppress(Exception):
                await link.close()

    async def execute(self, line: bytes) -> bytes:
        try:
            command = parse_command(line)
            reason = await self._apply(command)
        except CommandError as exc:
            reason = str(exc)
        if reason is None:
            return reply_ok(mode=self.daemon.modes.vehicle.value, arm=self.daemon.modes.arm.value)
        self.daemon.log.write(f"operator command refused: {reason}")
        return reply_error(reason)

    async def _apply(self, command: Command) -> str | None:
        """Carry out a validated command; return the reason it was refused, or None."""
        d, now = self.daemon, self.daemon.clock.now()
        if isinstance(command, StatusCommand):
            return None
        if isinstance(command, ModeCommand):
            return await self._mode(command.mode)
        if isinstance(command, ArmModeCommand):
            out = d.handle(Event(_ARM_EVENTS[command.mode], "operator", now))
            return out.reason if isinstance(out, Refusal) else None
        if d.loops is None:
            return "the loops are not running yet"
        if isinstance(command, ShapeCommand):
            shape = ArmShape.from_alpha_beta(np.radians(command.alpha_deg), np.radians(command.beta_deg))
            return self._set_shape(shape)
        if isinstance(command, TipPoseCommand):
            return self._tip(command)
        if isinstance(command, DiskAttitudeCommand):
            return self._hold(command)
        assert isinstance(command, WaypointsCommand)
        return self._start_waypoints(command)

    async def _mode(self, mode: str) -> str | None:
        d = self.daemon
        flight = d.devices.flight
        if mode in ("arm", "disarm"):
            if flight is None:
                return "no flight board link"
            result = await (flight.arm() if mode == "arm" else flight.disarm())
            if result.outcome.value != "accepted":
                return f"the flight board answered {result.outcome.value}"
        out = d.handle(Event(_MODE_EVENTS[mode], "operator", d.clock.now()))
        if isinstance(out, Refusal):
            return out.reason
        if mode == "takeoff" and d.loops is not None and flight is not None:
            up = np.array(d.loops.velocity.position) + np.array([0.0, 0.0, 1.0])
            d.loops.uav_reference = UavSetpoint(up, np.zeros(3), np.zeros(3))
            self._offboard = asyncio.create_task(self._enter_offboard())
        return None

    async def _enter_offboard(self) -> None:
        """PX4 needs the setpoint stream running before OFFBOARD: stream for a second, then switch."""
        d = self.daemon
        assert d.devices.flight is not None
        await d.clock.sleep(1.0)
        result = await d.devices.flight.set_mode(FlightMode.OFFBOARD)
        d.log.write(f"operator takeoff: OFFBOARD {result.outcome.value}")
        if result.outcome.value != "accepted":
            d.handle(Event(EventKind.LAND, "OFFBOARD refused by the flight board", d.clock.now()))

    def _hold(self, command: DiskAttitudeCommand) -> str | None:
        """Attitude hold of one end disk (IMU convention, world frame, yaw follows the UAV)."""
        d = self.daemon
        assert d.loops is not None
        previous = d.loops.disk_target
        d.loops.disk_target = (command.disk - 1, math.radians(command.pitch_deg), math.radians(command.roll_deg))
        if d.modes.arm.value == "attitude_hold":
            return None  # a new target for the mode already running
        out = d.handle(Event(EventKind.ARM_ATTITUDE_HOLD, f"disk {command.disk}", d.clock.now()))
        if isinstance(out, Refusal):
            d.loops.disk_target = previous
            return out.reason
        return None

    def _set_shape(self, shape: ArmShape) -> str | None:
        loops = self.daemon.loops
        assert loops is not None
        report = loops.arm.check_limits(shape)
        if not (np.all(report.bending_ok) and np.all(report.travel_ok)):
            return f"shape outside the arm's limits (bending ok {report.bending_ok.tolist()}, " \
                   f"motor travel ok {report.travel_ok.tolist()})"
        loops.desired_shape = shape
        return None

    def _tip(self, command: TipPoseCommand) -> str | None:
        loops = self.daemon.loops
        assert loops is not None
        target = np.eye(4)
        target[:3, 3] = command.position_m
        mode = "6d"
        if command.quaternion_wxyz is not None:
            q = np.asarray(command.quaternion_wxyz, dtype=np.float64)
            target[:3, :3] = rotation_matrix(q / np.linalg.norm(q))
        else:
            mode = "5d"
            axis = np.asarray(command.tool_axis, dtype=float)
            target[:3, 2] = axis / np.linalg.norm(axis)
        result = loops.arm.solve_ik(target, loops.desired_shape, mode=mode)
        if not result.success:
            return f"IK failed ({result.reason}): {result.position_error_mm:.1f} mm, {result.rotation_error_deg:.1f}°"
        return self._set_shape(result.shape)

    def _start_waypoints(self, command: WaypointsCommand) -> str | None:
        d = self.daemon
        assert d.loops is not None
        if d.modes.vehicle.value not in ("hold", "track"):
            return f"waypoints need the vehicle in hold or track, not {d.modes.vehicle.value}"
        if self._waypoints is not None:
            self._waypoints.cancel()
        self._waypoints = asyncio.create_task(self._fly(command))
        out = d.handle(Event(EventKind.TRACK, f"{len(command.points)} waypoints", d.clock.now()))
        return out.reason if isinstance(out, Refusal) else None

    async def _fly(self, command: WaypointsCommand) -> None:
        d = self.daemon
        assert d.loops is not None
        start = np.array(d.loops.velocity.position)
        for point in command.points:
            goal, t0 = np.asarray(point.position_m, dtype=float), d.clock.now()
            while (t := d.clock.now() - t0) <= point.duration_s:
                s = t / point.duration_s
                blend = 10 * s**3 - 15 * s**4 + 6 * s**5
                rate = (30 * s**2 - 60 * s**3 + 30 * s**4) / point.duration_s
                d.loops.uav_reference = UavSetpoint(start + (goal - start) * blend, (goal - start) * rate,
                                                    np.zeros(3), math.radians(point.yaw_deg))
                await d.clock.sleep(0.01)
            start = goal
        d.handle(Event(EventKind.HOLD, "waypoints done", d.clock.now()))
