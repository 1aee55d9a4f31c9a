"""Scheduler-level statistics: master-tick lateness, skipped ticks, load."""

from __future__ import annotations

from dataclasses import dataclass

from aet_rt.runtime.stats import LogHistogram, Percentiles, TaskSnapshot


@dataclass(frozen=True, slots=True)
class SchedulerSnapshot:
    """Master tick figures plus every task's snapshot, in run order."""

    time: float
    ticks: int
    skipped_ticks: int
    window_s: float
    window_ticks: int
    window_skipped: int
    tick_lateness: Percentiles
    load: float
    hook_errors: int
    tasks: tuple[TaskSnapshot, ...]

    def status_line(self) -> str:
        """One line for a per-second status log: tick figures, then each task's rate, lateness and faults."""
        tick = self.tick_lateness
        parts = [f"tick late p50 {tick.p50 * 1e6:.0f}µs p99 {tick.p99 * 1e6:.0f}µs skipped {self.window_skipped}"]
        parts.append(f"load {100 * self.load:.1f}%")
        for t in self.tasks:
            state = "" if t.enabled else " DISABLED"
            parts.append(
                f"{t.name} {t.achieved_hz:.1f}Hz exec p99 {t.exec_time.p99 * 1e6:.0f}µs"
                f" ovr {t.window_overruns} skip {t.window_skips} exc {t.exceptions}{state}"
            )
        return " | ".join(parts)

    def task(self, name: str) -> TaskSnapshot:
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(name)


class SchedulerStats:
    """Live master-tick statistics."""

    __slots__ = (
        "_late_pending",
        "busy_s",
        "hook_errors",
        "lateness",
        "skipped_ticks",
        "ticks",
        "window_skipped",
        "window_start",
        "window_ticks",
    )

    def __init__(self, now: float) -> None:
        self.ticks = self.skipped_ticks = self.hook_errors = 0
        self.lateness = LogHistogram()
        self._late_pending = self.lateness.pending  # kept by reset(): the tick appends to it directly
        self.reset_window(now)

    def reset_window(self, now: float) -> None:
        self.window_start = now
        self.window_ticks = self.window_skipped = 0
        self.busy_s = 0.0
        self.lateness.reset()

    def record_tick(self, lateness: float) -> None:
        self.ticks += 1
        self.window_ticks += 1
        late = self._late_pending
        late.append(lateness)
        if len(late) >= LogHistogram.FOLD_AT:
            self.lateness.fold()

    def record_skips(self, n: int) -> None:
        self.skipped_ticks += n
        self.window_skipped += n

    def record_busy(self, seconds: float) -> None:
        self.busy_s += seconds

    def snapshot(self, now: float, tasks: tuple[TaskSnapshot, ...]) -> SchedulerSnapshot:
        window = max(now - self.window_start, 0.0)
        return SchedulerSnapshot(
            time=now,
            ticks=self.ticks,
            skipped_ticks=self.skipped_ticks,
            window_s=window,
            window_ticks=self.window_ticks,
            window_skipped=self.window_skipped,
            tick_lateness=self.lateness.summary(),
            load=self.busy_s / window if window > 0 else 0.0,
            hook_errors=self.hook_errors,
            tasks=tasks,
        )
