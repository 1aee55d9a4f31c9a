"""The once-a-second status line: each task's rate and lateness p99, overruns, device health, modes."""

from __future__ import annotations

from collections.abc import Mapping

from aet_rt.runtime import SchedulerSnapshot
from aet_rt.state import DeviceState, VehicleState

_SHORT = {DeviceState.OK: "ok", DeviceState.DEGRADED: "DEGRADED", DeviceState.FAILED: "FAILED",
          DeviceState.ABSENT: "absent"}


def task_summary(snap: SchedulerSnapshot, placeholders: frozenset[str] = frozenset()) -> str:
    parts = []
    for t in snap.tasks:
        flag = "" if t.enabled else " DISABLED"
        note = " (placeholder)" if t.name in placeholders else ""
        parts.append(
            f"{t.name} {t.achieved_hz:.0f}Hz late p99 {t.lateness.p99 * 1e6:.0f}µs ovr {t.window_overruns}"
            f" skip {t.window_skips}{flag}{note}"
        )
    return " | ".join(parts)


def health_summary(state: VehicleState, groups: Mapping[str, tuple[str, ...]]) -> str:
    """``groups``: label → health record names (e.g. "imu" → ("imu1", "imu2", "imu3"))."""
    parts = []
    for label, names in groups.items():
        states = [state.health[n].value.state if n in state.health else DeviceState.ABSENT for n in names]
        ok = sum(s is DeviceState.OK for s in states)
        worst = max(states, key=lambda s: list(_SHORT).index(s))
        parts.append(f"{label} {_SHORT[worst]}" if len(names) == 1 else f"{label} {ok}/{len(names)} ok")
    return " ".join(parts)


def status_line(now: float, snap: SchedulerSnapshot, state: VehicleState, groups: Mapping[str, tuple[str, ...]],
                modes: str, placeholders: frozenset[str] = frozenset()) -> str:
    return f"[{now:9.3f}s] {task_summary(snap, placeholders)} || {health_summary(state, groups)} || {modes}"
