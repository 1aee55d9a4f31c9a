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


@dataclass(frozen=True, slots=True)
class HealthInputs:
    time_s: float
    servo_missing_in_window: tuple[int, ...]
    servo_overload: tuple[bool, ...]
    imu_age_s: tuple[float, ...]
    odometry_age_s: float
    heartbeat_age_s: float
    consecutive_overruns: int


@dataclass(slots=True)
class _Latch:
    active: bool = False
    clear_since: float | None = None


@dataclass(slots=True)
class FailsafeMonitor:
    thresholds: FailsafeThresholds = field(default_factory=FailsafeThresholds)
    _latches: dict[str, _Latch] = field(default_factory=dict)

    def evaluate(self, h: HealthInputs) -> list[Event]:
        t = self.thresholds
        events: list[Event] = []
        missing = [i for i, n in enumerate(h.servo_missing_in_window) if n >= t.servo_missing_replies]
        overload = [i for i, bad in enumerate(h.servo_overload) if bad]
        servo_reason = "; ".join(
            [f"servo {i}: {h.servo_missing_in_window[i]} missing replies in {t.servo_window_cycles} cycles"
             for i in missing] + [f"servo {i}: overload bit set" for i in overload]
        )
        self._edge(events, "servo", bool(servo_reason), h.time_s, EventKind.SERVO_FAULT,
                   EventKind.SERVO_RECOVERED, servo_reason or "servo replies and status clear")
        stale = [i for i, age in enumerate(h.imu_age_s) if age > t.imu_stale_s]
        self._edge(events, "imu", bool(stale), h.time_s, EventKind.IMU_STALE, None,
                   f"end-disk IMU(s) {stale} older than {t.imu_stale_s} s")
        self._edge(events, "odometry", h.odometry_age_s > t.odometry_loss_s, h.time_s, EventKind.ODOMETRY_LOST,
                   None, f"no odometry for {h.odometry_age_s:.3f} s (limit {t.odometry_loss_s} s)")
        self._edge(events, "link", h.heartbeat_age_s > t.heartbeat_loss_s, h.time_s, EventKind.LINK_LOST,
                   EventKind.LINK_RESTORED,
                   f"no flight-board heartbeat for {h.heartbeat_age_s:.3f} s (limit {t.heartbeat_loss_s} s)")
        self._edge(events, "overruns", h.consecutive_overruns >= t.consecutive_overruns, h.time_s,
                   EventKind.OVERRUNS, None, f"{h.consecutive_overruns} consecutive task overruns")
        return events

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
