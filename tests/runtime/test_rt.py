"""rt.py: a record of what was asked and granted, never an exception (run in child processes)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CHILD = """
import json, os, sys
from aet_rt.runtime.rt import request_realtime
if sys.argv[1] == "drop" and os.geteuid() == 0:
    os.setgid(65534); os.setuid(65534)  # become 'nobody' (after imports): no CAP_SYS_NICE, no CAP_IPC_LOCK
r = request_realtime(50, lock_memory=True, cpus=[0])
print(json.dumps({"fifo": r.scheduling.granted, "fifo_detail": r.scheduling.detail, "mlock": r.memory_lock.granted,
                  "policy": r.policy, "priority": r.priority, "affinity": r.affinity.granted, "lines": r.lines()}))
"""


def run_child(mode: str) -> dict[str, object]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", CHILD, mode], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    result: dict[str, object] = json.loads(out.stdout)
    return result


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to drop to an unprivileged user")
def test_unprivileged_gets_a_record_not_an_exception() -> None:
    r = run_child("drop")
    assert r["fifo"] is False and r["policy"] == "SCHED_OTHER"
    assert "CAP_SYS_NICE" in str(r["fifo_detail"])
    assert any("NOT granted" in line for line in r["lines"])  # type: ignore[union-attr]


def test_record_matches_the_policy_in_force() -> None:
    r = run_child("keep")
    assert r["policy"] == ("SCHED_FIFO" if r["fifo"] else "SCHED_OTHER")
    assert r["priority"] == (50 if r["fifo"] else 0)
