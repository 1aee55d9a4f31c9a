"""Benchmark: how much of its recording ``aet-run`` loses to a SIGKILL. Prints ONE JSON object.

Each trial is a trial of ``log_loss.py`` (``aet-run --config sim.yaml --real-time`` with a status line every
50 ms, killed by SIGKILL at a random instant, the kill's instant known in the log's time from polling the log),
with the run recorded (the default). Afterwards the MCAP file is read with the ``mcap`` library's own
``NonSeekingReader`` (a killed file has no summary or footer, so the seeking reader refuses it) up to its torn
tail, and ``lost_ms`` = kill instant − the newest state write in the file, both on the runtime clock (the recorded
``device servo_bus: ready`` line gives the log's origin). The log's own loss in the same trial is the same-run
baseline. Goal: ≤ 100 ms of the recording lost, the file readable.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(ROOT))

from tools.bench.log_loss import STAMP, paced_config, trial

ANCHOR = "device servo_bus: ready"


def _origin(log: Path) -> float:
    """The stamp (log time) of the anchor line."""
    for line in log.read_bytes().split(b"\n"):
        match = STAMP.match(line)
        if match and line.endswith(ANCHOR.encode()):
            return float(match.group(1))
    raise RuntimeError(f"no {ANCHOR!r} line in {log}")


def scan(path: Path) -> dict[str, Any]:
    from mcap.reader import NonSeekingReader

    n, newest, anchor, error = 0, 0, None, None
    with path.open("rb") as stream:
        try:
            for _, channel, message in NonSeekingReader(stream).iter_messages(log_time_order=False):
                n += 1
                if channel.topic.startswith("/state/"):
                    newest = max(newest, message.log_time)
                elif channel.topic == "/log" and anchor is None and ANCHOR.encode() in message.data:
                    anchor = message.log_time
        except Exception as exc:  # the torn tail of a killed file: everything before it was read
            error = type(exc).__name__
    return {"messages": n, "newest_s": newest * 1e-9, "anchor_s": None if anchor is None else anchor * 1e-9,
            "tail": error, "bytes": path.stat().st_size}


def one(config: Path, directory: Path, k: int, rng: random.Random, poll_s: float) -> dict[str, Any]:
    log = directory / f"run{k}.log"
    runs = directory / "state" / "aet-rt" / "runs"
    before = set(runs.glob("*.mcap")) if runs.exists() else set()
    row = trial(ROOT, config, log, rng, poll_s, None)
    [path] = set(runs.glob("*.mcap")) - before
    found = scan(path)
    if found["anchor_s"] is None:
        raise RuntimeError(f"{path}: no {ANCHOR!r} message")
    newest_log_time = found["newest_s"] - found["anchor_s"] + _origin(log)  # in the log's time
    return {"record_lost_ms": round((row["kill_at_s"] - newest_log_time) * 1e3, 1), "log_lost_ms": row["lost_ms"],
            "messages_readable": found["messages"], "tail": found["tail"], "file_bytes": found["bytes"],
            "kill_at_s": row["kill_at_s"], "pace": row["pace"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--poll-ms", type=float, default=2.0)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory(prefix="aet-record-loss-") as tmp:
        directory = Path(tmp)
        os.environ["XDG_STATE_HOME"] = str(directory / "state")  # the recordings go here (the default place)
        config = paced_config(directory)
        rows = [one(config, directory, k, rng, args.poll_ms * 1e-3) for k in range(args.trials)]
    lost = [r["record_lost_ms"] for r in rows]
    print(json.dumps({
        "bench": "record_loss", "goal": "record_lost_ms_max <= 100, every file readable by mcap's reader",
        "record_lost_ms_median": round(statistics.median(lost), 1), "record_lost_ms_max": max(lost),
        "log_lost_ms_median": round(statistics.median(r["log_lost_ms"] for r in rows), 1),
        "readable": all(r["messages_readable"] > 0 for r in rows), "trials": rows}, indent=1))


if __name__ == "__main__":
    main()
