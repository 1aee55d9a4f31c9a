"""The vehicle's explicit mode state machine: every transition is a table entry and is logged with its reason.

Vehicle modes: INIT → IDLE → ARMED → TAKEOFF → HOLD ⇄ TRACK → LAND → IDLE, plus LINK_LOST (the flight board
is unreachable: its own failsafe flies; we wait and recover to HOLD). Arm modes: OFF, ACTIVE (configuration
control), ATTITUDE_HOLD (an end disk holds its world attitude), RELAX (minimum tension, no shape control).
Operator commands and failsafe events are both :class:`Event`; an event that has no entry for the current mode is
refused with the reason and changes nothing.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import Enum


class VehicleMode(Enum):
    INIT = "init"
    IDLE = "idle"
    ARMED = "armed"
    TAKEOFF = "takeoff"
    HOLD = "hold"
    TRACK = "track"
    LAND = "land"
    LINK_LOST = "link_lost"


class ArmMode(Enum):
    OFF = "off"
    ACTIVE = "active"
    ATTITUDE_HOLD = "attitude_hold"
    RELAX = "relax"


class EventKind(Enum):
    DEVICES_READY = "devices_ready"
    ARM = "arm"
    DISARM = "disarm"
    TAKEOFF = "takeoff"
    AIRBORNE = "airborne"
    HOLD = "hold"
    TRACK = "track"
    LAND = "land"
    LANDED = "landed"
    ARM_ACTIVE = "arm_active"
    ARM_ATTITUDE_HOLD = "arm_attitude_hold"
    ARM_RELAX = "arm_relax"
    # failsafes
    SERVO_FAULT = "servo_fault"
    SERVO_RECOVERED = "servo_recovered"
    IMU_STALE = "imu_stale"
    ODOMETRY_LOST = "odometry_lost"
    LINK_LOST = "link_lost"
    LINK_RESTORED = "link_restored"
    OVERRUNS = "overruns"


@dataclass(frozen=True, slots=True)
class Event:
    kind: EventKind
    reason: str
    time_s: float
    source: str = "operator"


@dataclass(frozen=True, slots=True)
class Transition:
    time_s: float
    event: EventKind
    reason: str
    vehicle_from: VehicleMode
    vehicle_to: VehicleMode
    arm_from: ArmMode
    arm_to: ArmMode


@dataclass(frozen=True, slots=True)
class Refusal:
    time_s: float
    event: EventKind
    reason: str


V, A, E = VehicleMode, ArmMode, EventKind
_FLYING = (V.TAKEOFF, V.HOLD, V.TRACK)

# (mode, event) → next vehicle mode. Failsafe entries for every airborne mode are added below.
VEHICLE_TRANSITIONS: dict[tuple[VehicleMode, EventKind], VehicleMode] = {
    (V.INIT, E.DEVICES_READY): V.IDLE,
    (V.IDLE, E.ARM): V.ARMED,
    (V.ARMED, E.DISARM): V.IDLE,
    (V.ARMED, E.TAKEOFF): V.TAKEOFF,
    (V.TAKEOFF, E.AIRBORNE): V.HOLD,
    (V.HOLD, E.TRACK): V.TRACK,
    (V.TRACK, E.HOLD): V.HOLD,
    (V.TRACK, E.TRACK): V.TRACK,
    (V.LAND, E.LANDED): V.ARMED,
    (V.LINK_LOST, E.LINK_RESTORED): V.HOLD,
    (V.LINK_LOST, E.LANDED): V.ARMED,
}
for _mode in _FLYING:
    VEHICLE_TRANSITIONS[(_mode, E.LAND)] = V.LAND
    VEHICLE_TRANSITIONS[(_mode, E.ODOMETRY_LOST)] = V.LAND
    VEHICLE_TRANSITIONS[(_mode, E.LINK_LOST)] = V.LINK_LOST
    VEHICLE_TRANSITIONS[(_mode, E.OVERRUNS)] = V.HOLD if _mode is not V.TAKEOFF else V.LAND
VEHICLE_TRANSITIONS[(V.HOLD, E.OVERRUNS)] = V.LAND  # already holding: overruns persist → land
for _mode in (V.ARMED, V.LAND):
    VEHICLE_TRANSITIONS[(_mode, E.LINK_LOST)] = V.LINK_LOST

# Arm transitions are allowed in any vehicle mode but INIT; failsafes relax the arm.
ARM_TRANSITIONS: dict[tuple[ArmMode, EventKind], ArmMode] = {
    (A.OFF, E.ARM_ACTIVE): A.ACTIVE,
    (A.RELAX, E.ARM_ACTIVE): A.ACTIVE,
    (A.ACTIVE, E.ARM_ATTITUDE_HOLD): A.ATTITUDE_HOLD,
    (A.ATTITUDE_HOLD, E.ARM_ACTIVE): A.ACTIVE,
    (A.ACTIVE, E.ARM_RELAX): A.RELAX,
    (A.ATTITUDE_HOLD, E.ARM_RELAX): A.RELAX,
    (A.ACTIVE, E.SERVO_FAULT): A.RELAX,
    (A.ATTITUDE_HOLD, E.SERVO_FAULT): A.RELAX,
    (A.ATTITUDE_HOLD, E.IMU_STALE): A.ACTIVE,
}
# Events that are facts about the world: never refused, even when they change nothing.
_FACTS = frozenset({E.SERVO_FAULT, E.SERVO_RECOVERED, E.IMU_STALE, E.ODOMETRY_LOST, E.LINK_LOST,
                    E.LINK_RESTORED, E.OVERRUNS, E.LANDED, E.AIRBORNE})


class ModeMachine:
    """Holds the current modes; :meth:`handle` applies one event and returns what happened."""

    def __init__(self, history: int = 256) -> None:
        self.vehicle = VehicleMode.INIT
        self.arm = ArmMode.OFF
        self.transitions: deque[Transition] = deque(maxlen=history)
        self.refusals: deque[Refusal] = deque(maxlen=history)
        self._servo_fault_latched = False

    def handle(self, event: Event) -> Transition | Refusal | None:
        """Apply ``event``: a Transition (logged), a Refusal (logged, nothing changes) or None (a fact, no change)."""
        vehicle_to = VEHICLE_TRANSITIONS.get((self.vehicle, event.kind))
        arm_to = self._arm_target(event.kind)
        if event.kind is E.SERVO_FAULT:
            self._servo_fault_latched = True
        if event.kind is E.SERVO_RECOVERED:
            self._servo_fault_latched = False
        if vehicle_to is None and arm_to is None:
            if event.kind in _FACTS:
                return None
            refusal = Refusal(event.time_s, event.kind, self._why_refused(event.kind))
            self.refusals.append(refusal)
            return refusal
        t = Transition(event.time_s, event.kind, event.reason, self.vehicle, vehicle_to or self.vehicle,
                       self.arm, arm_to or self.arm)
        self.vehicle, self.arm = t.vehicle_to, t.arm_to
        self.transitions.append(t)
        return t

    def _arm_target(self, kind: EventKind) -> ArmMode | None:
        if self.vehicle is VehicleMode.INIT:
            return None
        if kind is E.ARM_ACTIVE and self._servo_fault_latched:
            return None  # a faulty servo must recover before the arm is driven again
        return ARM_TRANSITIONS.get((self.arm, kind))

    def _why_refused(self, kind: EventKind) -> str:
        if kind is E.ARM_ACTIVE and self._servo_fault_latched:
            return "arm cannot be activated while a servo fault is active"
        return f"'{kind.value}' is not allowed in vehicle mode '{self.vehicle.value}', arm mode '{self.arm.value}'"
