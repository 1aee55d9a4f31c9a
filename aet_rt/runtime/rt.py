"""Real-time privileges: SCHED_FIFO, mlockall and CPU affinity where permitted, and a record of what was granted.

Nothing here raises when not permitted: the daemon logs the returned ``RealtimeReport`` and runs on regardless
(the scheduler counts whatever lateness results).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_CPU_DMA_LATENCY = "/dev/cpu_dma_latency"
# The PM QoS request lasts while this descriptor stays open, so it is kept for the life of the process.
_latency_fd: int | None = None


@dataclass(frozen=True, slots=True)
class Grant:
    """One request: what was asked, whether it was granted, and why not."""

    requested: str
    granted: bool
    detail: str


@dataclass(frozen=True, slots=True)
class RealtimeReport:
    """What the process asked for and got; ``policy`` is the scheduling policy in force afterwards."""

    scheduling: Grant
    memory_lock: Grant
    affinity: Grant
    cpu_latency: Grant
    policy: str
    priority: int

    def lines(self) -> list[str]:
        out = [f"policy in force: {self.policy} priority {self.priority}"]
        for label, g in (
            ("scheduling", self.scheduling),
            ("memory lock", self.memory_lock),
            ("affinity", self.affinity),
        ):
            out.append(f"{label}: {g.requested} → {'granted' if g.granted else 'NOT granted'} ({g.detail})")
        return out


_POLICY_NAMES = {
    getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE") if hasattr(os, n)
}


def _current_policy() -> tuple[str, int]:
    try:
        policy = os.sched_getscheduler(0)
        priority = os.sched_getparam(0).sched_priority
    except (AttributeError, OSError):
        return "unknown", 0
    return _POLICY_NAMES.get(policy, str(policy)), priority


def _request_fifo(priority: int | None) -> Grant:
    if priority is None:
        return Grant("none", False, "not requested")
    asked = f"SCHED_FIFO {priority}"
    if not hasattr(os, "sched_setscheduler"):
        return Grant(asked, False, "os.sched_setscheduler unavailable on this platform")
    try:
        lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
        if not lo <= priority <= hi:
            return Grant(asked, False, f"priority outside {lo}..{hi}")
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return Grant(asked, False, f"{exc.strerror or exc} (needs root or CAP_SYS_NICE / RLIMIT_RTPRIO)")
    return Grant(asked, True, "ok")


def _request_mlock(lock: bool) -> Grant:
    if not lock:
        return Grant("none", False, "not requested")
    asked = "mlockall(MCL_CURRENT|MCL_FUTURE)"
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        rc = int(libc.mlockall(_MCL_CURRENT | _MCL_FUTURE))
    except (OSError, AttributeError) as exc:
        return Grant(asked, False, f"mlockall unavailable: {exc}")
    if rc != 0:
        err = ctypes.get_errno()
        return Grant(asked, False, f"{os.strerror(err)} (needs CAP_IPC_LOCK or a large RLIMIT_MEMLOCK)")
    return Grant(asked, True, "ok")


def _request_affinity(cpus: Iterable[int] | None) -> Grant:
    if cpus is None:
        return Grant("none", False, "not requested")
    wanted = sorted(set(cpus))
    asked = f"cpus {wanted}"
    if not hasattr(os, "sched_setaffinity"):
        return Grant(asked, False, "os.sched_setaffinity unavailable on this platform")
    try:
        os.sched_setaffinity(0, wanted)
        got = sorted(os.sched_getaffinity(0))
    except (OSError, ValueError) as exc:
        return Grant(asked, False, str(exc))
    return Grant(asked, got == wanted, f"now on cpus {got}")


def _request_cpu_latency(max_us: int | None) -> Grant:
    """Hold a PM QoS request on /dev/cpu_dma_latency (what cyclictest does): keeps CPUs out of deep idle states,
    whose exit latency otherwise adds tens of µs to every wake-up (KVM guests: haltpoll polls instead of halting)."""
    global _latency_fd
    if max_us is None:
        return Grant("none", False, "not requested")
    asked = f"cpu_dma_latency {max_us} us"
    try:
        fd = os.open(_CPU_DMA_LATENCY, os.O_WRONLY | os.O_CLOEXEC)
    except OSError as exc:
        return Grant(asked, False, f"{_CPU_DMA_LATENCY}: {exc.strerror or exc}")
    try:
        os.write(fd, struct.pack("i", max_us))
    except OSError as exc:
        os.close(fd)
        return Grant(asked, False, f"write {_CPU_DMA_LATENCY}: {exc.strerror or exc}")
    if _latency_fd is not None:
        os.close(_latency_fd)
    _latency_fd = fd
    return Grant(asked, True, "held while the process runs")


def request_realtime(
    priority: int | None = 50,
    *,
    lock_memory: bool = True,
    cpus: Iterable[int] | None = None,
    cpu_latency_us: int | None = 0,
) -> RealtimeReport:
    """Ask for SCHED_FIFO ``priority``, locked memory, CPU affinity and a CPU wake-up latency bound.

    Never raises for lack of permission; the report says what was granted and why not.
    """
    fifo = _request_fifo(priority)
    mlock = _request_mlock(lock_memory)
    affinity = _request_affinity(cpus)
    latency = _request_cpu_latency(cpu_latency_us)
    policy, prio = _current_policy()
    return RealtimeReport(fifo, mlock, affinity, latency, policy, prio)


def drop_realtime() -> RealtimeReport:
    """Return to SCHED_OTHER (e.g. before forking helpers that must not inherit FIFO)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        grant = Grant("SCHED_OTHER 0", True, "ok")
    except (AttributeError, OSError) as exc:
        grant = Grant("SCHED_OTHER 0", False, str(exc))
    none = Grant("none", False, "not requested")
    policy, prio = _current_policy()
    return RealtimeReport(grant, none, none, none, policy, prio)
