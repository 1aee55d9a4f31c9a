"""Missions: a list of operator commands with waits, run through the same command path an operator uses.

A mission never flies the vehicle itself: every step is a command the mode machine and the supervisor accept or
refuse, or a wait. A refused command, a wait that times out, or the vehicle leaving the mode a step needs ends the
mission with the reason logged; what the vehicle does then is the supervisor's (a failsafe keeps landing, a
hover keeps hovering). The ``--demo`` flight is :func:`demo_mission`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from aet_rt.app.commander import Commander
from aet_rt.app.daemon import Daemon
from aet_rt.control.commands import ArmModeCommand, Command, ModeCommand, ShapeCommand
from aet_rt.control.modes import VehicleMode

READY_POLL_S = 0.1


@dataclass(frozen=True, slots=True)
class Send:
    """Send a command; ``only_in``: the vehicle must be in that mode, else the mission ends."""

    command: Command
    only_in: VehicleMode | None = None


@dataclass(frozen=True, slots=True)
class Wait:
    seconds: float


@dataclass(frozen=True, slots=True)
class WaitFor:
    """Wait until the vehicle is in ``mode``; a timeout ends the mission."""

    mode: VehicleMode
    timeout_s: float


@dataclass(frozen=True, slots=True)
class WaitReady:
    """Wait until the flight board talks, odometry is fused and the devices are ready (vehicle IDLE)."""

    timeout_s: float = 10.0


Step = Send | Wait | WaitFor | WaitReady


class MissionEnded(Exception):
    """A step could not be carried out; the reason is the message."""


async def run_mission(daemon: Daemon, steps: Sequence[Step], name: str = "mission") -> bool:
    """Run ``steps`` in order; True if all were carried out."""
    commander = Commander(daemon, name)
    try:
        for i, step in enumerate(steps, 1):
            await _step(daemon, commander, step, i)
    except MissionEnded as exc:
        daemon.log.write(f"{name}: ended at step {i} of {len(steps)}: {exc}")
        return False
    daemon.log.write(f"{name}: complete ({len(steps)} steps)")
    return True


async def _step(daemon: Daemon, commander: Commander, step: Step, number: int) -> None:
    clock = daemon.clock
    if isinstance(step, Wait):
        await clock.sleep(step.seconds)
    elif isinstance(step, Send):
        if step.only_in is not None and daemon.modes.vehicle is not step.only_in:
            raise MissionEnded(f"the vehicle left {step.only_in.value} ({daemon.modes.vehicle.value})")
        reason = await commander.execute(step.command)
        if reason is not None:
            raise MissionEnded(f"{step.command.cmd} refused: {reason}")
    elif isinstance(step, WaitFor):
        await _until(daemon, lambda: daemon.modes.vehicle is step.mode, step.timeout_s,
                     f"not in {step.mode.value} after {step.timeout_s:g} s ({{mode}})")
    else:
        await _until(daemon, lambda: _ready(daemon), step.timeout_s,
                     f"flight board, odometry or devices not ready after {step.timeout_s:g} s ({{mode}})")


async def _until(daemon: Daemon, condition: object, timeout_s: float, why: str) -> None:
    assert callable(condition)
    deadline = daemon.clock.now() + timeout_s
    while not condition():
        if daemon.clock.now() >= deadline:
            raise MissionEnded(why.format(mode=daemon.modes.vehicle.value))
        await daemon.clock.sleep(READY_POLL_S)


def _ready(daemon: Daemon) -> bool:
    loops, board = daemon.loops, daemon.store.snapshot().flight_board
    alive = board.valid and board.age(daemon.clock.now()) < 1.5
    return (alive and loops is not None and not loops.velocity.odometry_lost
            and daemon.modes.vehicle is VehicleMode.IDLE)


# --- the demo: take off, hover, swing the arm, land --------------------------------------------------------------
CLIMB_TIMEOUT_S = 12.0
SWING_S = 8.0
SWING_AMPLITUDE_DEG = math.degrees(0.6)
SWING_PERIOD_S = 0.01


def _mode(mode: str) -> Send:
    return Send(ModeCommand(cmd="mode", mode=mode))  # type: ignore[arg-type]


def _shape(alpha_deg: tuple[float, float, float]) -> Send:
    return Send(ShapeCommand(cmd="shape", alpha_deg=alpha_deg, beta_deg=(0.0, 0.0, 0.0)), VehicleMode.HOLD)


def demo_mission() -> list[Step]:
    swing: list[Step] = []
    for k in range(round(SWING_S / SWING_PERIOD_S)):
        alpha = SWING_AMPLITUDE_DEG * (1 - math.cos(2 * math.pi * k * SWING_PERIOD_S / SWING_S)) / 2
        swing += [_shape((alpha, alpha / 2, 0.0)), Wait(SWING_PERIOD_S)]
    return [
        WaitReady(10.0), _mode("arm"), _mode("takeoff"), WaitFor(VehicleMode.HOLD, CLIMB_TIMEOUT_S),
        Send(ArmModeCommand(cmd="arm_mode", mode="active")), *swing, _shape((0.0, 0.0, 0.0)), Wait(2.0),
        _mode("land"), WaitFor(VehicleMode.IDLE, 20.0),
    ]


async def demo_flight(daemon: Daemon) -> None:
    await run_mission(daemon, demo_mission(), "demo")
