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


class PaceMeter:
    """How fast a paced simulation really runs, per status window, from simulated and wall seconds elapsed.

    A paced simulation never misses a tick: when the CPU cannot keep up it runs slower than the wall clock, and
    the rates in the status line (simulated time) still read nominal. The user must be told, or a slow machine
    looks like a healthy real-time run.
    """

    BEHIND = 0.95  # below this real-time factor in a window, the status line says so

    def __init__(self, sim_now: float, wall_elapsed: float) -> None:
        self._sim, self._wall = sim_now, wall_elapsed
        self.warned = False

    def window(self, sim_now: float, wall_elapsed: float) -> float | None:
        """This window's real-time factor (simulated s per wall s), or ``None`` when no wall time passed."""
        d_sim, d_wall = sim_now - self._sim, wall_elapsed - self._wall
        self._sim, self._wall = sim_now, wall_elapsed
        return d_sim / d_wall if d_wall > 0 else None

    def suffix(self, factor: float | None) -> str:
        """Status-line suffix: empty while the simulation keeps real time."""
        if factor is None or factor >= self.BEHIND:
            return ""
        return f" || sim {factor:.2f}× real time (CPU-bound)"


SLOW_SIM_NOTE = ("simulation is running slower than real time: this machine cannot run the whole simulated stack "
                 "(runtime + emulators + physics, one process) at wall-clock speed; every loop still runs at its "
                 "rate on simulated time, so control behaviour is unchanged, only slower to watch")
