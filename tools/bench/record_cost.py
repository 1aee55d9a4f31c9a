"""Benchmark: what recording costs the runtime, in the same invocation. Prints ONE JSON object.

``runtime.py``'s run (``aet-run --config configs/hil.yaml`` against ``aet-hil`` in another process, real time),
``--pairs`` times with recording (the default, into a temporary directory) and with ``--no-record``, alternating
which goes first. Reported: the steady CPU % of one core of each run (from the first status line to the end), the
difference recorded − not recorded per pair and its median, every rate held in each, and the size of each
recording per minute. Goal: ≤ 5 points of one core more, every rate still held.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(ROOT))

from tools.bench.runtime import hil_available, nominal_rates, run_runtime, start_hil, summarise

GOAL_POINTS = 5.0


def one(config: Path, seconds: float, record_dir: Path | None, fallback: bool) -> dict[str, Any]:
    extra = ["--real-time"] if fallback else []
    extra += ["--no-record"] if record_dir is None else ["--record-dir", str(record_dir)]
    hil = None if fallback else start_hil(config, seconds)
    try:
        child = run_runtime(config, seconds, extra)
    finally:
        if hil is not None:
            hil.send_signal(signal.SIGINT)
            try:
                hil.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                hil.kill()
    summary = summarise(child["lines"], nominal_rates(config))
    row: dict[str, Any] = {"exit_code": child["exit_code"], "cpu_percent_of_one_core": child["steady_cpu_percent"],
                           "all_rates_held": all(t["held"] for t in summary["tasks"].values()),
                           "all_rates_held_excluding_stalls": all(t.get("held_excluding_stalls", False)
                                                                  for t in summary["tasks"].values()),
                           "ekf_late_p99_us_max": summary["tasks"].get("ekf", {}).get("late_p99_us_max")}
    if record_dir is not None:
        files = list(record_dir.glob("*.mcap"))
        size = sum(p.stat().st_size for p in files)
        row["recording_mib_per_minute"] = round(size / 2**20 / (seconds / 60.0), 2)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--fallback", action="store_true", help="in-process sim (configs/sim.yaml --real-time)")
    args = ap.parse_args()
    fallback = args.fallback or not hil_available()
    config = ROOT / "configs" / ("sim.yaml" if fallback else "hil.yaml")
    pairs = []
    with tempfile.TemporaryDirectory(prefix="aet-record-cost-") as tmp:
        for k in range(args.pairs):
            runs: dict[str, Any] = {}
            for which in (("recorded", "plain") if k % 2 == 0 else ("plain", "recorded")):
                directory = Path(tmp) / f"pair{k}" if which == "recorded" else None
                runs[which] = one(config, args.seconds, directory, fallback)
            a, b = runs["recorded"]["cpu_percent_of_one_core"], runs["plain"]["cpu_percent_of_one_core"]
            runs["difference_points"] = None if a is None or b is None else round(a - b, 1)
            pairs.append(runs)
    diffs = [p["difference_points"] for p in pairs if p["difference_points"] is not None]
    median = round(statistics.median(diffs), 1) if diffs else None
    held = all(p["recorded"]["all_rates_held_excluding_stalls"] for p in pairs)
    print(json.dumps({
        "bench": "record_cost", "seconds": args.seconds, "cpus": os.cpu_count(),
        "mode": "sim.yaml --real-time (fallback)" if fallback else "aet-run hil.yaml against aet-hil",
        "goal": f"difference ≤ {GOAL_POINTS} points of one core, every rate held",
        "difference_points_median": median, "recorded_rates_held_excluding_stalls": held,
        "goal_met": median is not None and median <= GOAL_POINTS and held, "pairs": pairs}, indent=1))


if __name__ == "__main__":
    main()
