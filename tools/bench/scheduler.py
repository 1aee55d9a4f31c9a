"""Scheduler benchmark: 1 kHz lateness of the naive asyncio loop, our timerfd scheduler and the machine's floor.

Prints ONE JSON object. For each load (idle, and with CPU hogs in other processes) it measures, in the same run:
  * naive — four tasks at 1000/500/200/100 Hz, each its own coroutine on asyncio.sleep absolute deadlines;
  * sched — aet_rt.runtime.Scheduler on the timerfd master tick with the same four tasks and the same work;
  * floor — cyclictest (rt-tests) if installed, and the C timerfd loop of tools/bench/floor/timerfd_floor.c
    (compiled here with cc) whenever a compiler exists.
Each Python configuration runs in its own child process with SCHED_FIFO / mlockall / cpu_dma_latency when granted.
The machine's noise changes from second to second, so every load block runs in ``--rounds`` interleaved rounds
(order rotated each round) and each configuration's 1 µs latency histograms and counters are merged over its rounds.

Definitions, the same for every configuration: *lateness* is a wake-up's time minus the deadline it was sleeping
for (the oldest one not yet served; for cyclictest its own latency histogram). A deadline is *missed* when no
wake-up served it within one period: a late wake-up misses its deadline, and every deadline that passed meanwhile is
skipped and missed too (never caught up). Misses inside a wake-up gap ≥ 20 ms are also reported apart as
``missed_in_stalls``: this shared VM stalls the whole guest for ~100 ms at times, which no guest code can prevent.
CPU is % of one core (getrusage over the measured run).

usage: python tools/bench/scheduler.py [--seconds 10] [--rounds 5] [--hogs 1] [--fifo 50] [--lead-us 100]
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

# tools/bench/protocols.py is named like the package: keep this directory off the import path, the repo on it.
_HERE = _Path(__file__).resolve().parent
_sys.path[:] = [p for p in _sys.path if _Path(p or ".").resolve() != _HERE]
_sys.path.insert(0, str(_HERE.parents[1]))

import argparse
import asyncio
import json
import math
import multiprocessing
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from aet_rt.runtime import RealClock, Scheduler, TaskContext, TaskSpec, TimerfdTick, request_realtime

PERIOD = 1e-3
STALL_S = 20e-3
RATES = {"ekf": 1000, "speed": 500, "tension": 200, "geometric": 100}
PHASES = {"ekf": 0, "speed": 0, "tension": 1, "geometric": 3}
BUDGET_US = {"ekf": 300, "speed": 200, "tension": 200, "geometric": 400}


class Work:
    """A small, realistic amount of numpy per task (7-state EKF step, 6-servo PI, tension check, 9x6 solve)."""

    def __init__(self) -> None:
        rng = np.random.default_rng(0)
        self.x = np.zeros(7)
        self.x[0] = 1.0
        self.P = np.eye(7) * 0.1
        self.F = np.eye(7) + 0.001 * rng.standard_normal((7, 7))
        self.Q = np.eye(7) * 1e-6
        self.H = rng.standard_normal((3, 7))
        self.R = np.eye(3) * 1e-3
        self.z = rng.standard_normal(3)
        self.speed_i = np.zeros(6)
        self.J = rng.standard_normal((9, 6))
        self.w = rng.standard_normal(9)

    def ekf(self) -> None:
        x = self.F @ self.x
        P = self.F @ self.P @ self.F.T + self.Q
        S = self.H @ P @ self.H.T + self.R
        K = np.linalg.solve(S, self.H @ P).T
        self.x = x + K @ (self.z - self.H @ x)
        self.x[:4] /= np.linalg.norm(self.x[:4])
        self.P = (np.eye(7) - K @ self.H) @ P

    def speed(self) -> None:
        err = np.sin(self.x[:6]) - 0.01 * self.speed_i
        self.speed_i = np.clip(self.speed_i + err * 0.002, -5.0, 5.0)
        np.clip(2.0 * err + 0.5 * self.speed_i, -3.0, 3.0)

    def tension(self) -> None:
        load = np.abs(self.speed_i) * 0.3
        np.where(load < 0.05, 1.0, 0.0).sum()

    def geometric(self) -> None:
        np.linalg.lstsq(self.J, self.w, rcond=None)


def _warm(work: Work) -> None:
    for _ in range(300):
        work.ekf(), work.speed(), work.tension(), work.geometric()


def _sparse(us: np.ndarray) -> dict[str, int]:
    bins, counts = np.unique(np.floor(np.maximum(us, 0.0)).astype(np.int64), return_counts=True)
    return {str(int(b)): int(c) for b, c in zip(bins, counts, strict=True)}


def _record(
    hist: dict[str, int], deadlines: int, missed: int, stall_missed: int, cpu_s: float, wall_s: float
) -> dict[str, Any]:
    """One round's raw figures; rounds of the same configuration are merged by ``merge``."""
    return {
        "deadlines": deadlines,
        "missed": missed,
        "missed_in_stalls": stall_missed,
        "cpu_s": cpu_s,
        "wall_s": wall_s,
        "hist": hist,
    }


def merge(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rounds if "hist" in r]
    if not ok:
        return {"error": [r.get("error") for r in rounds]}
    counts: dict[int, int] = {}
    for r in ok:
        for k, v in r["hist"].items():
            counts[int(k)] = counts.get(int(k), 0) + int(v)
    bins = np.array(sorted(counts), dtype=np.int64)
    cum = np.cumsum([counts[b] for b in bins])
    total = int(cum[-1]) if cum.size else 0
    deadlines = sum(r["deadlines"] for r in ok)
    missed = sum(r["missed"] for r in ok)
    stalls = sum(r["missed_in_stalls"] for r in ok)
    out: dict[str, Any] = {
        "rounds": len(ok),
        "deadlines": deadlines,
        "wakeups": total,
        "p50_us": float(bins[np.searchsorted(cum, 0.5 * total, side="right")]) if total else None,
        "p99_us": float(bins[np.searchsorted(cum, 0.99 * total, side="right")]) if total else None,
        "max_us": float(bins[-1]) if total else None,
        "missed": missed,
        "missed_pct": round(100.0 * missed / deadlines, 4),
        "missed_in_stalls": stalls,
        "missed_excl_stalls_pct": round(100.0 * (missed - stalls) / deadlines, 4),
        "cpu_pct": round(100.0 * sum(r["cpu_s"] for r in ok) / sum(r["wall_s"] for r in ok), 2),
        "p99_us_per_round": [_round_p99(r["hist"]) for r in ok],
    }
    out["p99_us_round_median"] = float(np.median(out["p99_us_per_round"]))
    extras = {
        k: v
        for k, v in ok[-1].items()
        if k
        not in (
            "hist",
            "deadlines",
            "missed",
            "missed_in_stalls",
            "cpu_s",
            "wall_s",
            "p50_us",
            "p99_us",
            "max_us",
            "missed_pct",
            "missed_excl_stalls_pct",
            "cpu_pct",
            "wakeups",
        )
    }
    if extras:
        out["last_round"] = extras
    return out


def _round_p99(hist: dict[str, int]) -> float:
    bins = sorted((int(k), v) for k, v in hist.items())
    total = sum(v for _, v in bins)
    seen = 0
    for b, v in bins:
        seen += v
        if seen > 0.99 * total:
            return float(b)
    return float(bins[-1][0]) if bins else 0.0


class Tally:
    """Lateness samples (preallocated) and miss counts of the 1 kHz task."""

    def __init__(self, n: int) -> None:
        self.lat = np.empty(n + 16)
        self.n = self.missed = self.stall_missed = 0

    def wake(self, lateness: float, missed: int) -> None:
        if self.n < self.lat.size:
            self.lat[self.n] = lateness
            self.n += 1
        self.missed += missed
        if lateness >= STALL_S:
            self.stall_missed += missed

    def record(self, deadlines: int, cpu_s: float, wall_s: float) -> dict[str, Any]:
        hist = _sparse(self.lat[: self.n] * 1e6)
        return _record(hist, deadlines, self.missed, self.stall_missed, cpu_s, wall_s)


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


# --- (a) the naive loop ------------------------------------------------------------------------------------------
async def _naive_task(rate: float, fn: Any, t0: float, end: float, tally: Tally | None) -> None:
    loop = asyncio.get_running_loop()
    period = 1.0 / rate
    k = 0
    while t0 + k * period < end:
        deadline = t0 + k * period
        await asyncio.sleep(deadline - loop.time())
        now = loop.time()
        served = max(k, math.floor((now - t0) / period + 1e-9))  # serve the latest passed deadline, no catch-up
        if tally is not None:
            late = now - deadline
            tally.wake(late, served - k + (1 if now - (t0 + served * period) >= period else 0))
        fn()
        k = served + 1


async def run_naive(seconds: float, work: Work) -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    n = round(seconds * 1000)
    tally = Tally(n)
    t0 = loop.time() + 0.05
    end = t0 + n * PERIOD - PERIOD / 2
    cpu0, wall0 = _cpu(), time.perf_counter()
    await asyncio.gather(
        *(
            _naive_task(
                RATES[name], getattr(work, name), t0 + PHASES[name] * PERIOD, end, tally if name == "ekf" else None
            )
            for name in RATES
        )
    )
    return tally.record(n, _cpu() - cpu0, time.perf_counter() - wall0)


# --- (b) our scheduler ---------------------------------------------------------------------------------------------
async def run_sched(seconds: float, work: Work, lead_s: float = 0.0) -> dict[str, Any]:
    n = round(seconds * 1000)
    tally = Tally(n)
    last = [-1]

    def ekf(ctx: TaskContext) -> None:
        # Lateness versus the oldest deadline not served yet (the one the tick was waiting for).
        pending = last[0] + 1
        late = ctx.now - sched.deadline(pending)
        tally.wake(late, ctx.tick - pending + (1 if ctx.now - ctx.deadline >= PERIOD else 0))
        last[0] = ctx.tick
        work.ekf()

    def plain(name: str) -> Any:
        fn = getattr(work, name)
        return lambda ctx: fn()

    specs = [
        TaskSpec(
            name=name,
            rate_hz=RATES[name],
            phase=PHASES[name],
            budget_us=BUDGET_US[name],
            fn=ekf if name == "ekf" else plain(name),
        )
        for name in RATES
    ]
    clock = RealClock()
    sched = Scheduler(specs, clock, tick=TimerfdTick(PERIOD, lead_s=lead_s, clock=clock))
    cpu0, wall0 = _cpu(), time.perf_counter()
    snap = await sched.run(duration=seconds, start_delay=0.05)
    cpu, wall = _cpu() - cpu0, time.perf_counter() - wall0
    tail = max(0, n - 1 - last[0])  # ticks skipped at the very end (the run stopped inside a stall)
    tally.missed += tail
    if tail and clock.now() - sched.deadline(last[0] + 1) >= STALL_S:
        tally.stall_missed += tail
    out = tally.record(n, cpu, wall)
    ekf_snap = snap.task("ekf")
    out["in_flight_stats"] = {  # the scheduler's own histograms, as a cross-check of the exact figures above
        "tick_p50_us": round(snap.tick_lateness.p50 * 1e6, 1),
        "tick_p99_us": round(snap.tick_lateness.p99 * 1e6, 1),
        "ekf_p99_us": round(ekf_snap.lateness.p99 * 1e6, 1),
        "skipped_ticks": snap.skipped_ticks,
        "load_pct": round(100 * snap.load, 2),
    }
    out["exec_p50_us"] = {t.name: round(t.exec_time.p50 * 1e6, 1) for t in snap.tasks}
    out["exec_p99_us"] = {t.name: round(t.exec_time.p99 * 1e6, 1) for t in snap.tasks}
    out["overruns"] = {t.name: t.overruns for t in snap.tasks}
    out["achieved_hz"] = {t.name: round(t.achieved_hz, 2) for t in snap.tasks}
    return out


def child_main(kind: str, seconds: float, fifo: int, lead_us: float) -> None:
    report = request_realtime(fifo if fifo > 0 else None, lock_memory=fifo > 0, cpu_latency_us=0 if fifo > 0 else None)
    work = Work()
    _warm(work)
    if kind == "naive":
        result = asyncio.run(run_naive(seconds, work))
    else:
        result = asyncio.run(run_sched(seconds, work, lead_us * 1e-6 if kind == "sched_lead" else 0.0))
        result["lead_us"] = lead_us if kind == "sched_lead" else 0.0
    result["rt"] = {
        "policy": report.policy,
        "priority": report.priority,
        "mlock": report.memory_lock.granted,
        "cpu_dma_latency": report.cpu_latency.granted,
    }
    print(json.dumps(result))


def run_child(kind: str, seconds: float, fifo: int, lead_us: float = 0.0) -> dict[str, Any]:
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--child",
        kind,
        "--seconds",
        str(seconds),
        "--fifo",
        str(fifo),
        "--lead-us",
        str(lead_us),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds * 4 + 60)
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1:] or ["failed"]}
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


# --- (c) the floor -------------------------------------------------------------------------------------------------
def run_cyclictest(seconds: float, fifo: int) -> dict[str, Any] | None:
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    duration = max(1, round(seconds))  # -D takes whole seconds
    hist_us = 200_000  # 1 µs bins up to 200 ms, so stalls are measured rather than lumped into "overflow"
    cmd = [exe, "-m", "-i", "1000", "-D", str(duration), "-q", "-h", str(hist_us), "-t", "1"]
    if fifo > 0:
        cmd[1:1] = ["-p", str(fifo)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=duration * 4 + 60)
    wall = time.perf_counter() - wall0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    bins = np.zeros(hist_us + 1, dtype=np.int64)
    for m in re.finditer(r"^(\d+) (\d+)", out.stdout, re.M):
        bins[min(int(m.group(1)), hist_us)] += int(m.group(2))
    overflow = re.search(r"# Histogram Overflows: (\d+)", out.stdout)
    bins[hist_us] += int(overflow.group(1)) if overflow else 0
    total = int(bins.sum())
    if total == 0:
        return {"tool": "cyclictest", "error": out.stderr.strip()[-300:]}
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    deadlines = duration * 1000
    # cyclictest skips deadlines that passed during a late wake-up without a sample: every deadline not served by
    # an on-time (< 1 period) wake-up is a miss. A wake-up L µs late missed its own and floor(L/1000) more.
    missed = max(0, deadlines - int(bins[:1000].sum()))
    stall_bins = np.arange(20_000, hist_us + 1)
    stall_missed = int((bins[20_000:] * (1 + stall_bins // 1000)).sum())
    nz = np.nonzero(bins)[0]
    hist = {str(int(i)): int(bins[i]) for i in nz}
    result = _record(hist, deadlines, missed, min(stall_missed, missed), cpu, wall)
    result["tool"] = "cyclictest"
    return result


def build_c_floor(tmp: Path) -> Path | None:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    exe = tmp / "timerfd_floor"
    src = Path(__file__).resolve().parent / "floor" / "timerfd_floor.c"
    res = subprocess.run([cc, "-O2", "-o", str(exe), str(src)], capture_output=True, text=True)
    return exe if res.returncode == 0 else None


def run_c_floor(exe: Path | None, seconds: float, fifo: int) -> dict[str, Any] | None:
    if exe is None:
        return None
    out = subprocess.run([str(exe), str(seconds), str(fifo)], capture_output=True, text=True, timeout=seconds * 4 + 60)
    if out.returncode != 0:
        return {"tool": "timerfd_floor.c", "error": out.stderr.strip()[-300:]}
    result: dict[str, Any] = json.loads(out.stdout)
    return result


# --- orchestration -------------------------------------------------------------------------------------------------
def _hog() -> None:
    x = 0
    while True:
        x += 1


def start_hogs(n: int) -> list[multiprocessing.process.BaseProcess]:
    ctx = multiprocessing.get_context("spawn")
    hogs = [ctx.Process(target=_hog, daemon=True) for _ in range(n)]
    for h in hogs:
        h.start()
    time.sleep(0.5)  # let them get going (bench code may use time directly)
    return hogs


def stop_hogs(hogs: list[multiprocessing.process.BaseProcess]) -> None:
    for h in hogs:
        h.terminate()
    for h in hogs:
        h.join(5)


def _p99_goals(floor_p99: float, ours_p99: float, naive_p99: float) -> dict[str, Any]:
    limit = 1.5 * floor_p99
    if floor_p99 <= 100:
        limit = min(limit, 150.0)
    gain = naive_p99 / ours_p99 if ours_p99 else math.inf
    return {
        "floor_p99_us": floor_p99,
        "p99_us": ours_p99,
        "p99_limit_us": round(limit, 1),
        "p99_within_limit": ours_p99 <= limit,
        "p99_gain_vs_naive": round(gain, 2),
        "p99_gain_ok": gain >= 7.0,
    }


def goals(block: dict[str, Any], which: str) -> dict[str, Any]:
    """The brief's goals, on pooled figures and on the median of per-round p99s (robust to one noisy round)."""
    floor = block.get("floor") or block.get("floor_timerfd_c")
    naive, ours = block.get("naive") or {}, block.get(which) or {}
    if not floor or "p99_us" not in floor or "p99_us" not in ours or "p99_us" not in naive:
        return {"evaluated": False}
    return {
        "floor_used": floor.get("tool"),
        "pooled": _p99_goals(floor["p99_us"], ours["p99_us"], naive["p99_us"]),
        "round_median": _p99_goals(
            floor["p99_us_round_median"], ours["p99_us_round_median"], naive["p99_us_round_median"]
        ),
        "missed_limit_pct": round(floor["missed_pct"] + 0.01, 4),
        "missed_within_limit": ours["missed_pct"] <= floor["missed_pct"] + 0.01,
        "missed_excl_stalls_limit_pct": round(floor["missed_excl_stalls_pct"] + 0.01, 4),
        "missed_excl_stalls_within_limit": ours["missed_excl_stalls_pct"] <= floor["missed_excl_stalls_pct"] + 0.01,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="seconds per configuration and load")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds the seconds are split into")
    ap.add_argument("--hogs", type=int, default=1, help="CPU-hog processes for the loaded runs")
    ap.add_argument("--fifo", type=int, default=50, help="SCHED_FIFO priority (0: none)")
    ap.add_argument("--lead-us", type=float, default=100.0, help="timer lead (spin) of the sched_lead configuration")
    ap.add_argument("--child", choices=("naive", "sched", "sched_lead"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child_main(args.child, args.seconds, args.fifo, args.lead_us)
        return
    result: dict[str, Any] = {
        "bench": "scheduler",
        "seconds_per_config": args.seconds,
        "rounds": args.rounds,
        "lead_us": args.lead_us,
        "period_us": 1000,
        "fifo_priority": args.fifo,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "kernel": platform.release(),
            "euid": os.geteuid(),
            "loadavg_start": list(os.getloadavg()),
        },
    }
    per_round = args.seconds / args.rounds
    with tempfile.TemporaryDirectory() as tmp:
        c_floor = build_c_floor(Path(tmp))
        runners: dict[str, Callable[[], dict[str, Any] | None]] = {
            "floor": lambda: run_cyclictest(per_round, args.fifo),
            "floor_timerfd_c": lambda: run_c_floor(c_floor, per_round, args.fifo),
            "naive": lambda: run_child("naive", per_round, args.fifo),
            "sched": lambda: run_child("sched", per_round, args.fifo),
            "sched_lead": lambda: run_child("sched_lead", per_round, args.fifo, args.lead_us),
        }
        names = list(runners)
        for load in ("idle", "hog"):
            rounds: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
            hogs = start_hogs(args.hogs) if load == "hog" else []
            try:
                for i in range(args.rounds):
                    for name in names[i % len(names) :] + names[: i % len(names)]:
                        rec = runners[name]()
                        if rec is not None:
                            rounds[name].append(rec)
            finally:
                stop_hogs(hogs)
            block: dict[str, Any] = {"hogs": len(hogs)}
            for name in names:
                block[name] = merge(rounds[name]) if rounds[name] else None
            if block["floor"] is not None:
                block["floor"]["tool"] = "cyclictest"
            if block["floor_timerfd_c"] is not None:
                block["floor_timerfd_c"]["tool"] = "timerfd_floor.c"
            block["goals"] = {"sched": goals(block, "sched"), "sched_lead": goals(block, "sched_lead")}
            result[load] = block
    result["machine"]["loadavg_end"] = list(os.getloadavg())
    print(json.dumps(result))


if __name__ == "__main__":
    main()
