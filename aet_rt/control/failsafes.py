"""Failsafe detection: device health in, edge-triggered mode events out (pure; the caller supplies the time).

Each trigger has a configurable threshold; detection is bounded by its window (a servo fault is seen within
``servo_window_cycles`` speed-loop cycles, a stale IMU within ``imu_stale_s`` plus one evaluation period).
Recovery events fire only after the condition has been clear for ``recover_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from aet_rt.control.modes import Event, EventKind


@dataclass(frozen=True, slots=True)
class FailsafeThresholds:
    servo_missing_replies: int = 5  # missing/corrupt replies of one servo within the window
    servo_window_cycles: int = 50  # 0.1 s of the 500 Hz cycle
    imu_stale_s: float = 0.1
    odometry_loss_s: float = 0.2
    heartbeat_loss_s: float = 1.5
    consecutive_overruns: int = 10
    recover_s: float = 1.0
    imu_frozen_s: float = 0.2  # a live sensor's noise never repeats a sample bit for bit this long
    attitude_unhealthy_s: float = 2.0  # the gyro alone holds the attitude this long (accelerometer gated out)
    odometry_jump_m: float = 0.5  # odometry this far from the fused estimate: a relocalisation jump
    battery_low: float = 0.25  # remaining fraction
    battery_critical: float = 0.12
    operator_lost_s: float | None = None  # None: the operator's silence is not a fault


@dataclass(frozen=True, slots=True)
class HealthInputs:
    time_s: float
    servo_missing_in_window: tuple[int, ...]
    servo_overload: tuple[bool, ...]
    imu_age_s: tuple[float, ...]
    odometry_age_s: float
    heartbeat_age_s: float
    consecutive_overruns: int
    servo_status_errors: tuple[int, ...] = ()  # each servo's status ERR bits other than overload (0x20)
    imu_frozen_s: tuple[float, ...] = ()  # how long each end disk's samples have been bit-identical
    servo_bus_up: bool = True  # the bus link is open and its driver running
    disabled_tasks: tuple[str, ...] = ()
    attitude_healthy: bool = True
    odometry_offset_m: float = 0.0  # |newest odometry position − where the previous sample predicted it|
    battery_remaining: float | None = None
    geofence_breach: str = ""  # why the vehicle is outside the fence, or empty
    operator_silent_s: float = 0.0
    tracking: bool = False

_STATUS_NAMES = {0x01: "supply voltage out of range", 0x04: "over-temperature", 0x08: "over-current"}
_STATUS_FAULTS = sum(_STATUS_NAMES)


def _status_names(bits: int) -> str:
    return ", ".join(name for bit, name in _STATUS_NAMES.items() if bits & bit)


# Tasks whose loss leaves the vehicle unflyable by us (the board must land it) vs. the arm uncontrolled.
FLIGHT_TASKS = frozenset({"ekf", "position"})


@dataclass(slots=True)
class _Latch:
    active: bool = False
    clear_since: float | None = None


@dataclass(slots=True)
class FailsafeMonitor:
    thresholds: FailsafeThresholds = field(default_factory=FailsafeThresholds)
    _latches: dict[str, _Latch] = field(default_factory=dict)
    _unhealthy_since: float | None = None

    def evaluate(self, h: HealthInputs) -> list[Event]:
        t = self.thresholds
        events: list[Event] = []
        missing = [i for i, n in enumerate(h.servo_missing_in_window) if n >= t.servo_missing_replies]
        overload = [i for i, bad in enumerate(h.servo_overload) if bad]
        status = [(i, bits) for i, bits in enumerate(h.servo_status_errors) if bits & _STATUS_FAULTS]
        servo_reason = "; ".join(
            [f"servo {i}: {h.servo_missing_in_window[i]} missing replies in {t.servo_window_cycles} cycles"
             for i in missing] + [f"servo {i}: overload bit set" for i in overload]
            + [f"servo {i}: {_status_names(bits)}" for i, bits in status]
        )
        self._edge(events, "servo", bool(servo_reason), h.time_s, EventKind.SERVO_FAULT,
                   EventKind.SERVO_RECOVERED, servo_reason or "servo replies and status clear")
        stale = [i for i, age in enumerate(h.imu_age_s) if age > t.imu_stale_s]
        frozen = [i for i, held in enumerate(h.imu_frozen_s) if held > t.imu_frozen_s]
        imu_reason = "; ".join(([f"end-disk IMU(s) {stale} older than {t.imu_stale_s} s"] if stale else [])
                               + ([f"end-disk IMU(s) {frozen} frozen (identical samples)"] if frozen else []))
        self._edge(events, "imu", bool(imu_reason), h.time_s, EventKind.IMU_STALE, None, imu_reason)
        self._edge(events, "odometry", h.odometry_age_s > t.odometry_loss_s, h.time_s, EventKind.ODOMETRY_LOST,
                   None, f"no odometry for {h.odometry_age_s:.3f} s (limit {t.odometry_loss_s} s)")
        self._edge(events, "link", h.heartbeat_age_s > t.heartbeat_loss_s, h.time_s, EventKind.LINK_LOST,
                   EventKind.LINK_RESTORED,
                   f"no flight-board heartbeat for {h.heartbeat_age_s:.3f} s (limit {t.heartbeat_loss_s} s)")
        self._edge(events, "overruns", h.consecutive_overruns >= t.consecutive_overruns, h.time_s,
                   EventKind.OVERRUNS, None, f"{h.consecutive_overruns} consecutive task overruns")
        self._faults(events, h)
        return events

    def _faults(self, events: list[Event], h: HealthInputs) -> None:
        t, now = self.thresholds, h.time_s
        all_missing = bool(h.servo_missing_in_window) and min(h.servo_missing_in_window) >= t.servo_missing_replies
        bus_reason = "servo bus link lost" if not h.servo_bus_up else "no servo on the bus answers"
        self._edge(events, "servo_bus", not h.servo_bus_up or all_missing, now, EventKind.SERVO_BUS_LOST, None,
                   bus_reason)
        flight = sorted(set(h.disabled_tasks) & FLIGHT_TASKS)
        arm = sorted(set(h.disabled_tasks) - FLIGHT_TASKS)
        self._edge(events, "arm_tasks", bool(arm), now, EventKind.TASK_FAILED, None, f"task(s) {arm} disabled")
        if h.attitude_healthy:
            self._unhealthy_since = None
        elif self._unhealthy_since is None:
            self._unhealthy_since = now
        blind_for = 0.0 if self._unhealthy_since is None else now - self._unhealthy_since
        why_blind = ([f"task(s) {flight} disabled"] if flight else []) + \
                    ([f"attitude estimate unhealthy for {blind_for:.1f} s"] if blind_for >= t.attitude_unhealthy_s
                     else [])
        self._edge(events, "control", bool(why_blind), now, EventKind.CONTROL_LOST, None, "; ".join(why_blind))
        self._edge(events, "odometry_jump", h.odometry_offset_m > t.odometry_jump_m, now, EventKind.ODOMETRY_LOST,
                   None, f"odometry jumped {h.odometry_offset_m:.2f} m (limit {t.odometry_jump_m} m)")
        battery = h.battery_remaining
        self._edge(events, "battery_low", battery is not None and battery < t.battery_low, now,
                   EventKind.BATTERY_LOW, None, f"battery at {100 * (battery or 0.0):.0f} %")
        self._edge(events, "battery_critical", battery is not None and battery < t.battery_critical, now,
                   EventKind.BATTERY_CRITICAL, None, f"battery critical at {100 * (battery or 0.0):.0f} %")
        self._edge(events, "geofence", bool(h.geofence_breach), now, EventKind.GEOFENCE, None, h.geofence_breach)
        silent = t.operator_lost_s is not None and h.tracking and h.operator_silent_s > t.operator_lost_s
        self._edge(events, "operator", silent, now, EventKind.OPERATOR_LOST, None,
                   f"no operator contact for {h.operator_silent_s:.1f} s during TRACK")

    def _edge(
        self,
        events: list[Event],
        name: str,
        bad: bool,
        now: float,
        onset: EventKind,
        recovery: EventKind | None,
        reason: str,
    ) -> None:
        latch = self._latches.setdefault(name, _Latch())
        if bad:
            latch.clear_since = None
            if not latch.active:
                latch.active = True
                events.append(Event(onset, reason, now, source="failsafe"))
            return
        if not latch.active:
            return
        if latch.clear_since is None:
            latch.clear_since = now
        if now - latch.clear_since >= self.thresholds.recover_s:
            latch.active = False
            latch.clear_since = None
            if recovery is not None:
                events.append(Event(recovery, f"{name} healthy for {self.thresholds.recover_s} s", now, "failsafe"))
