"""Benchmark: replay speed of ``aet-replay`` on a recording of the demo flight. Prints ONE JSON object.

In one invocation: the original run (``aet-run --config configs/sim.yaml --virtual --demo --duration S``, the
simulated vehicle on the virtual clock, recorded: the same-run baseline), then ``aet-replay`` of its recording,
each timed in wall seconds in this process (imports excluded), and the replay's result. Speed = simulated seconds
per wall second; the goal is >= 20x real time.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(ROOT))

from aet_rt.app.main import main as aet_run
from aet_rt.replay import read_recording, replay

GOAL_X = 20.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds of the demo flight")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        code = aet_run(["--config", str(ROOT / "configs" / "sim.yaml"), "--virtual", "--demo", "--duration",
                        str(args.duration), "--log", f"{tmp}/run.log", "--record-dir", tmp])
        run_s = time.perf_counter() - t0
        if code != 0:
            raise SystemExit(f"aet-run exited {code}")
        (path,) = Path(tmp).glob("*.mcap")
        t0 = time.perf_counter()
        recording = read_recording(path)
        read_s = time.perf_counter() - t0
        result = replay(recording)
        replay_s = time.perf_counter() - t0
        size = path.stat().st_size
    simulated = result.simulated_s
    out = {"simulated_s": round(simulated, 3), "recording_mib": round(size / 2**20, 2),
           "original_run_wall_s": round(run_s, 3), "original_run_x_real_time": round(simulated / run_s, 2),
           "replay_wall_s": round(replay_s, 3), "of_which_reading_s": round(read_s, 3),
           "replay_x_real_time": round(simulated / replay_s, 2), "replay_vs_original": round(run_s / replay_s, 2),
           "goal_x_real_time": GOAL_X, "goal_met": simulated / replay_s >= GOAL_X,
           "identical": result.identical, "outputs_compared": result.compared}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
