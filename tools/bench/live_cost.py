"""Benchmark: what ``aet-run --live`` costs, in the same invocation. Prints ONE JSON object.

The simulated vehicle paced by the wall clock (``--real-time``: what a person watching the live view runs),
``--pairs`` times recorded with ``--live`` and a client watching (tests/live/client.js subscribed to the scene,
the frames, the bending angles and the 500 Hz arm shape: the scene is built only while someone looks) and
recorded without ``--live``, alternating which goes first. Reported: each run's CPU % of one core (user + system
of the aet-run process, simulator included, over a steady window: from 1 s after the daemon's first log line
to 2 s before the end; start-up imports would swamp the difference), the difference per pair and its median, and
the scenes the client received per second. Needs node and ``npm ci --prefix tests/live``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
CLIENT = ROOT / "tests" / "live" / "client.js"
TOPICS = ("/live/scene", "/live/tf", "/live/arm", "/state/arm_shape")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process (/proc/PID/stat fields 14 and 15)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _run(duration_s: float, live: bool, tmp: Path) -> dict[str, Any]:
    argv = [sys.executable, "-m", "aet_rt.app.main", "--config", "configs/sim.yaml", "--real-time", "--demo",
            "--duration", str(duration_s), "--record-dir", str(tmp), "--log", str(tmp / "run.log")]
    if live:
        argv += ["--live", "--live-port", "0"]
    started = time.monotonic()
    run = subprocess.Popen(argv, cwd=ROOT, stderr=subprocess.PIPE, text=True,
                           env={**os.environ, "XDG_STATE_HOME": str(tmp)})
    assert run.stderr is not None
    client = None
    if live:
        while (line := run.stderr.readline()) and not (found := re.search(r"(ws://[\d.]+:\d+)", line)):
            pass
        client = subprocess.Popen(["node", str(CLIENT), found.group(1), str(duration_s + 60), *TOPICS],
                                  stdout=subprocess.PIPE, text=True)
    log = tmp / "run.log"
    while not (log.exists() and "aet-run: " in log.read_text()):
        time.sleep(0.05)
    time.sleep(1.0)
    a, ta = _cpu_s(run.pid), time.monotonic()
    time.sleep(duration_s - 3.0)
    b, tb = _cpu_s(run.pid), time.monotonic()
    run.stderr.read()
    status = run.wait()
    out: dict[str, Any] = {"live": live, "exit": status, "wall_s": round(time.monotonic() - started, 2),
                           "window_s": round(tb - ta, 2), "cpu_percent": round(100.0 * (b - a) / (tb - ta), 1)}
    if client is not None:
        report = json.loads(client.communicate(timeout=60)[0])
        scene = report["topics"]["/live/scene"]
        span = (int(scene["last"]) - int(scene["first"])) / 1e9
        out.update(scenes=scene["count"], scene_hz=round((scene["count"] - 1) / span, 2),
                   arm_shapes=report["topics"]["/state/arm_shape"]["count"])
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--duration", type=float, default=10.0, help="seconds of each run (paced: wall = simulated)")
    args = p.parse_args()
    pairs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.pairs):
            order = (True, False) if i % 2 == 0 else (False, True)
            runs = {live: _run(args.duration, live, Path(tmp)) for live in order}
            pairs.append({"live": runs[True], "recorded_only": runs[False],
                          "difference_points": round(runs[True]["cpu_percent"] - runs[False]["cpu_percent"], 1)})
    print(json.dumps({"benchmark": "live_cost", "duration_s": args.duration, "pairs": pairs,
                      "median_difference_points": statistics.median(p["difference_points"] for p in pairs),
                      "cpus": os.cpu_count(), "load_at_end": os.getloadavg()[0]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
