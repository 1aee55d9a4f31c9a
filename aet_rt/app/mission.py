"""The ``--demo`` mission: take off, hover, swing the arm, land — on the simulated vehicle (or a real one).

It acts only through the operator's levers: mode events to the mode machine, MAVLink commands through the
FlightLink, and the references the 100 Hz loops follow (UAV position reference, desired arm shape).
"""

from __future__ import annotations

import math

import numpy as np

from aet_rt.app.daemon import Daemon
from aet_rt.control.modes import Event, EventKind, Transition, VehicleMode
from aet_rt.control.uav import UavSetpoint
from aet_rt.devices.flight_commands import CommandOutcome
from aet_rt.devices.flight_modes import FlightMode
from aet_rt.kinematics.shape import ArmShape

TAKEOFF_ALTITUDE_M = 1.5
CLIMB_S = 4.0
SWING_S = 8.0
SWING_AMPLITUDE_RAD = 0.6
DESCENT_S = 5.0


def _ramp(t: float, duration: float) -> tuple[float, float, float]:
    """Minimum-jerk 0 → 1 over ``duration``: value, rate, acceleration."""
    s = min(max(t / duration, 0.0), 1.0)
    value = 10 * s**3 - 15 * s**4 + 6 * s**5
    rate = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    accel = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    return value, rate, accel


def _setpoint(start: np.ndarray, dz: float, t: float, duration: float) -> UavSetpoint:
    value, rate, accel = _ramp(t, duration)
    e_z = np.array([0.0, 0.0, 1.0])
    return UavSetpoint(start + dz * value * e_z, dz * rate * e_z, dz * accel * e_z)


def _board_alive(daemon: Daemon) -> bool:
    board = daemon.store.snapshot().flight_board
    return board.valid and board.age(daemon.clock.now()) < 1.5


async def demo_flight(daemon: Daemon) -> None:
    log, clock = daemon.log.write, daemon.clock
    flight, loops = daemon.devices.flight, daemon.loops
    if flight is None or loops is None:
        log("demo: no flight board link; nothing to fly")
        return
    deadline = clock.now() + 10.0
    while not (_board_alive(daemon) and not loops.velocity.odometry_lost) and clock.now() < deadline:
        await clock.sleep(0.1)
    if clock.now() >= deadline:
        log("demo: flight board or odometry not ready after 10 s; demo abandoned")
        return
    start = np.array(loops.velocity.position)
    loops.uav_reference = UavSetpoint(start, np.zeros(3), np.zeros(3))
    if not isinstance(daemon.handle(Event(EventKind.ARM, "demo", clock.now())), Transition):
        return
    result = await flight.arm()
    if result.outcome is not CommandOutcome.ACCEPTED:
        log(f"demo: the flight board refused to arm ({result.outcome.value}); demo abandoned")
        daemon.handle(Event(EventKind.DISARM, "arming refused", clock.now()))
        return
    daemon.handle(Event(EventKind.TAKEOFF, "demo", clock.now()))
    t0 = clock.now()
    offboard = False
    while True:
        t = clock.now() - t0
        loops.uav_reference = _setpoint(start, TAKEOFF_ALTITUDE_M, t, CLIMB_S)
        if not offboard and t > 1.0:  # PX4 wants setpoints streaming before it enters OFFBOARD
            mode = await flight.set_mode(FlightMode.OFFBOARD)
            offboard = mode.outcome is CommandOutcome.ACCEPTED
            log(f"demo: OFFBOARD {'accepted' if offboard else f'refused ({mode.outcome.value})'}")
            if not offboard:
                daemon.handle(Event(EventKind.LAND, "offboard refused", clock.now()))
                return
        if loops.velocity.position[2] - start[2] > 0.85 * TAKEOFF_ALTITUDE_M and t > CLIMB_S:
            break
        if t > 3 * CLIMB_S:
            log("demo: take-off did not reach altitude; landing")
            await _land(daemon, start)
            return
        await clock.sleep(0.05)
    daemon.handle(Event(EventKind.AIRBORNE, f"at {loops.velocity.position[2]:.2f} m", clock.now()))
    daemon.handle(Event(EventKind.ARM_ACTIVE, "demo", clock.now()))
    t1 = clock.now()
    while (t := clock.now() - t1) < SWING_S:
        if daemon.modes.vehicle is not VehicleMode.HOLD:
            log(f"demo: vehicle left HOLD ({daemon.modes.vehicle.value}); arm motion stopped")
            break
        alpha = SWING_AMPLITUDE_RAD * (1 - math.cos(2 * math.pi * t / SWING_S)) / 2
        loops.desired_shape = ArmShape.from_alpha_beta(np.array([alpha, alpha / 2, 0.0]), np.array([0.0, 0.0, 0.0]))
        await clock.sleep(0.01)
    loops.desired_shape = ArmShape(np.zeros((3, 2)))
    await clock.sleep(2.0)
    await _land(daemon, start)


async def _land(daemon: Daemon, ground: np.ndarray) -> None:
    clock, loops = daemon.clock, daemon.loops
    assert loops is not None and daemon.devices.flight is not None
    daemon.handle(Event(EventKind.LAND, "demo", clock.now()))
    top = np.array(loops.velocity.position)
    t0 = clock.now()
    while clock.now() - t0 < DESCENT_S + 5.0:
        loops.uav_reference = _setpoint(top, -(top[2] - ground[2]) - 0.2, clock.now() - t0, DESCENT_S)
        if clock.now() - t0 > DESCENT_S and abs(loops.velocity.velocity[2]) < 0.05:
            break
        await clock.sleep(0.05)
    daemon.handle(Event(EventKind.LANDED, f"at {loops.velocity.position[2]:.2f} m", clock.now()))
    result = await daemon.devices.flight.disarm()
    daemon.log.write(f"demo: disarm {result.outcome.value}")
    daemon.handle(Event(EventKind.DISARM, "demo complete", clock.now()))
    daemon.handle(Event(EventKind.ARM_RELAX, "demo complete", clock.now()))
