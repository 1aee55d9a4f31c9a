"""Benchmark: how much of its log ``aet-run`` loses to a SIGKILL. Prints ONE JSON object.

``aet-run --config sim.yaml --real-time --log FILE`` (the simulated vehicle on virtual time paced by the wall
clock, a status line every 50 ms) is killed with SIGKILL at a random instant, ``--trials`` times. While it runs,
this process polls the file (every ``--poll-ms``) and notes when each stamped line became visible; from those
and the pace of the last second the kill's instant is known in the log's time (a lower bound, see ``trial``).
Reported per trial: ``lost_ms`` = kill instant − last stamp in the file afterwards (it includes up to one status
period: no line was due since the last one), and ``lines_lost`` = status lines due before the kill but missing.
A log that shows no progress while it runs (the baseline's 8 KiB buffer) is timed with this run's pace.

``in_process``: the writer alone, a loop offering a line every ms while it burns the CPU between them (as the 1 kHz
tasks do): the age of each line when it reached the OS (what a SIGKILL at that instant would have lost), p50, p99
and max, on the same machine in the same run.

``--root DIR`` runs another checkout's ``aet-run`` with the same config (e.g. the code before the log writer:
8 KiB buffered, never flushed until exit) as the same-run baseline. Goal: ≤ 100 ms of records lost.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)  # tools/bench holds a protocols.py that must not shadow the package
STAMP = re.compile(rb"^\[\s*(-?[0-9.]+)s\] ")
PERIOD_S = 0.05
WINDOW_S = 1.0


def paced_config(directory: Path) -> Path:
    path = directory / "log-loss.yaml"
    path.write_text(f"extends: {ROOT / 'configs' / 'sim.yaml'}\nlogging:\n  status_period_s: {PERIOD_S}\n",
                    encoding="utf-8")
    return path


def _stamps(data: bytes) -> list[float]:
    """The stamps of the complete lines of ``data``."""
    out = []
    for line in data.split(b"\n")[:-1]:
        match = STAMP.match(line)
        if match:
            out.append(float(match.group(1)))
    return out


def trial(root: Path, config: Path, log: Path, rng: random.Random, poll_s: float,
          pace_ref: float | None) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "aet_rt.app.main", "--config", str(config), "--real-time", "--duration", "60",
           "--log", str(log)]
    proc = subprocess.Popen(cmd, cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seen: list[tuple[float, float]] = []  # (wall time of the poll, newest stamp visible)
    size, kill_after, started = 0, rng.uniform(2.0, 4.0), time.monotonic()
    try:
        while True:
            now = time.monotonic()
            if seen and now - seen[0][0] >= kill_after:
                break
            if log.exists() and log.stat().st_size != size:
                data = log.read_bytes()
                size = len(data)
                stamps = _stamps(data)
                if stamps and stamps[-1] >= 1.0:  # start-up over: virtual time is paced by now
                    seen.append((now, stamps[-1]))
            if not seen and pace_ref is not None and now - started > 12.0:  # the baseline's buffered log shows
                # nothing: count from here (its stamp is surely ≥ 0), so its losses can only come out low
                seen.append((now, 0.0))
            if proc.poll() is not None:
                err = proc.stderr.read().decode() if proc.stderr is not None else ""
                raise RuntimeError(f"aet-run ended early: {err[-400:]}")
            time.sleep(poll_s)
        killed_at = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
        if proc.stderr is not None:
            proc.stderr.close()
    # A line visible at wall time t was logged by t: the daemon's time at the kill is at least the newest stamp
    # seen plus the pace of the last second (virtual s per wall s: under 1 on a machine too loaded to keep up)
    # times the wall time since. A lower bound: the figures below can only be low, by the writer's latency then.
    recent = [(t, v) for t, v in seen if t >= killed_at - WINDOW_S] or seen[-1:]
    pace = (recent[-1][1] - recent[0][1]) / max(recent[-1][0] - recent[0][0], 1e-9)
    if pace < 0.05 and pace_ref is not None:  # a log that showed no progress (buffered): the other run's pace
        pace = pace_ref
    last = max(_stamps(log.read_bytes()), default=0.0)
    kill_stamp = max(v + pace * (killed_at - t) for t, v in recent)
    due = [k * PERIOD_S for k in range(1, int(kill_stamp / PERIOD_S + 1e-9) + 1)]
    return {"kill_at_s": round(kill_stamp, 3), "last_stamp_s": last, "lost_ms": round((kill_stamp - last) * 1e3, 1),
            "lines_lost": sum(1 for t in due if t > last + 1e-6), "pace": round(pace, 3)}


def in_process(seconds: float) -> dict[str, Any]:
    sys.path.insert(0, str(ROOT))
    from aet_rt.app.logwriter import LogWriter

    ages: list[float] = []

    class Timed:
        def __init__(self, out: Any) -> None:
            self.out = out

        def write(self, text: str) -> int:
            n = self.out.write(text)
            self.out.flush()
            done = time.monotonic()
            ages.extend(done - float(line.split(" ", 1)[0]) for line in text.splitlines())
            return int(n)

        def flush(self) -> None:
            self.out.flush()

        def fileno(self) -> int:
            return int(self.out.fileno())

    with tempfile.TemporaryDirectory(prefix="aet-log-loss-") as tmp, open(Path(tmp, "w.log"), "w") as out:
        writer = LogWriter(Timed(out), now=time.monotonic)  # type: ignore[arg-type]
        end, k = time.monotonic() + seconds, 0
        while (now := time.monotonic()) < end:
            writer.offer(f"{now} line {k}\n")
            k += 1
            while time.monotonic() < now + 1e-3:  # the loop's own work until the next line
                pass
        writer.drain()
    ages.sort()
    return {"lines": len(ages), "age_ms_p50": round(ages[len(ages) // 2] * 1e3, 2),
            "age_ms_p99": round(ages[int(len(ages) * 0.99)] * 1e3, 2), "age_ms_max": round(ages[-1] * 1e3, 2),
            "fsyncs": writer.fsyncs}


def run(root: Path, trials: int, seed: int, poll_s: float, pace_ref: float | None = None) -> dict[str, Any]:
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix="aet-log-loss-") as tmp:
        directory = Path(tmp)
        config = paced_config(directory)
        rows = [trial(root, config, directory / f"run{i}.log", rng, poll_s, pace_ref) for i in range(trials)]
    lost = [r["lost_ms"] for r in rows]
    return {
        "root": str(root),
        "lost_ms_median": round(statistics.median(lost), 1),
        "lost_ms_max": max(lost),
        "lines_lost_max": max(r["lines_lost"] for r in rows),
        "pace_median": statistics.median(r["pace"] for r in rows),
        "trials": rows,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--poll-ms", type=float, default=2.0)
    ap.add_argument("--in-process-s", type=float, default=5.0)
    ap.add_argument("--root", type=Path, default=None, help="also run this checkout's aet-run (the baseline)")
    args = ap.parse_args()
    result: dict[str, Any] = {
        "bench": "log_loss",
        "config": f"configs/sim.yaml, --real-time, status every {PERIOD_S * 1e3:.0f} ms, --log FILE, SIGKILL",
        "goal": "lost_ms_max <= 100",
        "in_process": in_process(args.in_process_s),
        "this": run(ROOT, args.trials, args.seed, args.poll_ms * 1e-3),
    }
    if args.root is not None:
        pace = result["this"]["pace_median"]
        result["baseline"] = run(args.root.resolve(), args.trials, args.seed, args.poll_ms * 1e-3, pace)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
