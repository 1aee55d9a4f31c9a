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
    SERVO_BUS_LOST = "servo_bus_lost"  # the whole bus: unplugged, or no servo answering
    TASK_FAILED = "task_failed"  # an arm task disabled after repeated exceptions
    CONTROL_LOST = "control_lost"  # we can no longer fly the vehicle (estimate, odometry or flight task gone)
    GEOFENCE = "geofence"
    BATTERY_LOW = "battery_low"
    BATTERY_CRITICAL = "battery_critical"
    OPERATOR_LOST = "operator_lost"
    MONITOR_STALLED = "monitor_stalled"  # the failsafe monitor itself stopped: its watchdog lands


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
    VEHICLE_TRANSITIONS[(_mode, E.LINK_LOST)] = V.LINK_LOST
    for _kind in (E.ODOMETRY_LOST, E.SERVO_BUS_LOST, E.TASK_FAILED, E.CONTROL_LOST, E.BATTERY_CRITICAL,
                  E.MONITOR_STALLED):
        VEHICLE_TRANSITIONS[(_mode, _kind)] = V.LAND
    for _kind in (E.OVERRUNS, E.GEOFENCE, E.OPERATOR_LOST):
        # the path is what is stopped first; holding already (or still climbing): land
        VEHICLE_TRANSITIONS[(_mode, _kind)] = V.HOLD if _mode is V.TRACK else V.LAND
# A landing the operator asked for, or one caused by a fault that still lets us hold, can be taken over.
VEHICLE_TRANSITIONS[(V.LAND, E.HOLD)] = V.HOLD
# Faults that make us unable to fly: the board lands on its own from any phase our descent could be in.
for _kind in (E.CONTROL_LOST, E.ODOMETRY_LOST):
    VEHICLE_TRANSITIONS[(V.LAND, _kind)] = V.LAND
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
for _arm in (A.ACTIVE, A.ATTITUDE_HOLD):
    ARM_TRANSITIONS[(_arm, E.SERVO_BUS_LOST)] = A.RELAX
    ARM_TRANSITIONS[(_arm, E.TASK_FAILED)] = A.RELAX
# Events that are facts about the world: never refused, even when they change nothing.
_FACTS = frozenset({E.SERVO_FAULT, E.SERVO_RECOVERED, E.IMU_STALE, E.ODOMETRY_LOST, E.LINK_LOST,
                    E.LINK_RESTORED, E.OVERRUNS, E.LANDED, E.AIRBORNE, E.SERVO_BUS_LOST, E.TASK_FAILED,
                    E.CONTROL_LOST, E.GEOFENCE, E.BATTERY_LOW, E.BATTERY_CRITICAL, E.OPERATOR_LOST,
                    E.MONITOR_STALLED})
# Landings no hold can replace: the cause leaves us unable to hold (or it would only come back).
_FORCED_LANDINGS = frozenset({E.ODOMETRY_LOST, E.SERVO_BUS_LOST, E.TASK_FAILED, E.CONTROL_LOST,
                              E.BATTERY_CRITICAL, E.MONITOR_STALLED})
# Events that need the arm's servos answering; refused while the bus is lost or a servo is faulty.
_NEEDS_SERVOS = frozenset({E.ARM_ACTIVE, E.ARM_ATTITUDE_HOLD})


class ModeMachine:
    """Holds the current modes; :meth:`handle` applies one event and returns what happened."""

    def __init__(self, history: int = 256) -> None:
        self.vehicle = VehicleMode.INIT
        self.arm = ArmMode.OFF
        self.transitions: deque[Transition] = deque(maxlen=history)
        self.refusals: deque[Refusal] = deque(maxlen=history)
        self._servo_fault_latched = False
        self._forced_landing: str | None = None  # why a landing may not be taken over
        self._before_link_lost: VehicleMode | None = None
        self.battery_low = False

    def allows(self, kind: EventKind) -> str | None:
        """None if ``kind`` would be accepted now (nothing is changed), else the reason it would be refused."""
        if self._refusal_reason(kind) is not None:
            return self._refusal_reason(kind)
        if VEHICLE_TRANSITIONS.get((self.vehicle, kind)) is None and self._arm_target(kind) is None:
            return None if kind in _FACTS else self._why_refused(kind)
        return None

    def _refusal_reason(self, kind: EventKind) -> str | None:
        if kind is E.HOLD and self.vehicle is V.LAND and self._forced_landing is not None:
            return f"the landing cannot be taken over: {self._forced_landing}"
        if kind is E.TAKEOFF and self.battery_low:
            return "battery low: take-off refused"
        return None

    def handle(self, event: Event) -> Transition | Refusal | None:
        """Apply ``event``: a Transition (logged), a Refusal (logged, nothing changes) or None (a fact, no change)."""
        blocked = self._refusal_reason(event.kind)
        if blocked is not None:
            refused = Refusal(event.time_s, event.kind, blocked)
            self.refusals.append(refused)
            return refused
        vehicle_to = self._vehicle_target(event.kind)
        arm_to = self._arm_target(event.kind)
        if event.kind in (E.SERVO_FAULT, E.SERVO_BUS_LOST):
            self._servo_fault_latched = True
        if event.kind is E.SERVO_RECOVERED:
            self._servo_fault_latched = False
        if event.kind in (E.BATTERY_LOW, E.BATTERY_CRITICAL):
            self.battery_low = True
        if vehicle_to is None and arm_to is None:
            if event.kind in _FACTS:
                return None
            refusal = Refusal(event.time_s, event.kind, self._why_refused(event.kind))
            self.refusals.append(refusal)
            return refusal
        t = Transition(event.time_s, event.kind, event.reason, self.vehicle, vehicle_to or self.vehicle,
                       self.arm, arm_to or self.arm)
        if t.vehicle_to is V.LINK_LOST and t.vehicle_from is not V.LINK_LOST:
            self._before_link_lost = t.vehicle_from
        if t.vehicle_to is V.LAND and t.vehicle_from is not V.LAND:
            self._forced_landing = event.reason if event.kind in _FORCED_LANDINGS else None
        elif t.vehicle_to is V.LAND and event.kind in _FORCED_LANDINGS:
            self._forced_landing = event.reason
        self.vehicle, self.arm = t.vehicle_to, t.arm_to
        self.transitions.append(t)
        return t

    def _vehicle_target(self, kind: EventKind) -> VehicleMode | None:
        target = VEHICLE_TRANSITIONS.get((self.vehicle, kind))
        if kind is E.LINK_RESTORED and target is V.HOLD and self._before_link_lost is V.LAND:
            return V.LAND  # a landing interrupted by the link goes on landing: never a milder response after
        if kind is E.LINK_RESTORED and target is V.HOLD and self._before_link_lost in (V.ARMED, V.IDLE):
            return V.ARMED
        return target

    def _arm_target(self, kind: EventKind) -> ArmMode | None:
        if self.vehicle is VehicleMode.INIT:
            return None
        if kind in _NEEDS_SERVOS and self._servo_fault_latched:
            return None  # a faulty servo must recover before the arm is driven again
        return ARM_TRANSITIONS.get((self.arm, kind))

    def _why_refused(self, kind: EventKind) -> str:
        if kind in _NEEDS_SERVOS and self._servo_fault_latched:
            return "arm cannot be activated while a servo fault is active"
        return f"'{kind.value}' is not allowed in vehicle mode '{self.vehicle.value}', arm mode '{self.arm.value}'"
