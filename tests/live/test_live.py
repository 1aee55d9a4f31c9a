"""``aet-run --live`` seen by an independent client of the Foxglove WebSocket protocol (tests/live/client.js: the
npm package ``@foxglove/ws-protocol`` over ``ws``, CDR decoded by ``@foxglove/cdr`` from the advertised ros2msg
schema text): it subscribes to the scene, the frame transforms and two CDR state channels and receives them at
their rates; the schemas decode; the server offers nothing but the time (read-only).

The run is the simulated vehicle on the unpaced virtual clock, so rates are measured on the messages' log times
(runtime = simulated seconds), not on the wall clock: an unpaced run goes as fast as this machine allows.
Needs node and ``npm ci --prefix tests/live`` (``make test`` does it when npm is there); without them the test
skips, and fails under CI=true (tests/external.py).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from aet_rt.config import load_config
from tests.external import missing, require_tool

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
CONFIG = ROOT / "configs" / "sim.yaml"
SIM_S = 6.0  # simulated seconds: a few hundred scenes, ~3000 arm shapes
WALL_TIMEOUT_S = 240.0  # a loaded 2-core machine runs this virtual flight at about 1/3 of real time
TOPICS = ("/live/scene", "/live/tf", "/live/arm", "/state/arm_shape", "/state/uav_estimate")


def _client_ready() -> Path:
    require_tool("node")
    if not (HERE / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        missing("tests/live/node_modules", "run `npm ci --prefix tests/live` (make test does, when npm is on PATH)")
    return HERE / "client.js"


def _start_run(tmp_path: Path) -> tuple[subprocess.Popen[str], str]:
    env = {**os.environ, "XDG_STATE_HOME": str(tmp_path / "state")}
    argv = [sys.executable, "-m", "aet_rt.app.main", "--config", str(CONFIG), "--virtual", "--demo", "--live",
            "--live-port", "0", "--duration", str(SIM_S), "--record-dir", str(tmp_path), "--log",
            str(tmp_path / "run.log")]
    run = subprocess.Popen(argv, cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
    assert run.stderr is not None
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        line = run.stderr.readline()
        found = re.search(r"live view on (ws://127\.0\.0\.1:\d+)", line)
        if found:
            return run, found.group(1)
        if not line and run.poll() is not None:
            break
    run.kill()
    pytest.fail(f"aet-run --live did not announce its server: exit {run.poll()}")


def _rate(entry: dict[str, Any]) -> float:
    span_s = (int(entry["last"]) - int(entry["first"])) / 1e9
    return float((entry["count"] - 1) / span_s)


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    client = _client_ready()
    tmp_path = tmp_path_factory.mktemp("live")
    run, url = _start_run(tmp_path)
    try:
        out = subprocess.run(["node", str(client), url, str(WALL_TIMEOUT_S), *TOPICS], capture_output=True,
                             text=True, timeout=WALL_TIMEOUT_S + 30.0, check=False)
        stderr = run.communicate(timeout=60.0)[1]
    finally:
        if run.poll() is None:
            run.kill()
    assert out.returncode == 0, out.stderr
    assert run.returncode == 0, stderr
    report: dict[str, Any] = json.loads(out.stdout)
    report["recording"] = next(tmp_path.glob("*.mcap"))
    return report


def test_the_server_is_read_only(live: dict[str, Any]) -> None:
    assert live["errors"] == []
    assert live["capabilities"] == ["time"]  # no clientPublish, parameters, services, connectionGraph, assets


def test_the_scene_comes_at_30_hz_of_simulated_time(live: dict[str, Any]) -> None:
    scene = live["topics"]["/live/scene"]
    assert scene["channel"]["encoding"] == "json" and scene["channel"]["schemaName"] == "foxglove.SceneUpdate"
    assert (int(scene["last"]) - int(scene["first"])) / 1e9 > 2.0  # a window worth measuring
    # On the grid of 1/30 s, each scene at the first 2 ms tick after its instant: (n-1)/span >= 30 - 0.03.
    assert _rate(scene) >= 29.95, scene["count"]
    assert scene["decodeErrors"] == 0, scene["firstError"]
    assert set(scene["entityIds"]) == {"uav", "arm/estimate", "arm/desired", "tip_target"}
    entities = {e["id"]: e for e in scene["lastMessage"]["entities"]}
    assert entities["uav"]["frame_id"] == "uav" and entities["arm/estimate"]["frame_id"] == "arm_base"
    line = entities["arm/estimate"]["lines"][0]["points"]
    assert len(line) == 27 and line[0] == {"x": 0.0, "y": 0.0, "z": 0.0}
    assert 0.55 < line[-1]["z"] <= 0.634  # the hanging arm's tip, 3 × 211 mm of arc along +z_B
    assert len(entities["arm/estimate"]["cylinders"]) == 4  # the base disk and the three end disks


def test_the_frames_link_the_world_to_the_arm(live: dict[str, Any]) -> None:
    tf = live["topics"]["/live/tf"]
    assert tf["decodeErrors"] == 0 and _rate(tf) >= 29.95
    pairs = [(t["parent_frame_id"], t["child_frame_id"]) for t in tf["lastMessage"]["transforms"]]
    assert pairs == [("world", "uav"), ("uav", "arm_base")]
    assert tf["lastMessage"]["transforms"][1]["translation"]["z"] == pytest.approx(-0.140)


def test_the_bending_angles_for_the_plots(live: dict[str, Any]) -> None:
    arm = live["topics"]["/live/arm"]
    assert arm["decodeErrors"] == 0 and _rate(arm) >= 29.95
    message = arm["lastMessage"]
    assert len(message["estimate"]["alpha"]) == 3 and len(message["desired"]["beta"]) == 3
    assert all(0.0 <= a < 135.0 for a in message["estimate"]["alpha"])


@pytest.mark.parametrize(("topic", "task"), [("/state/arm_shape", "speed"), ("/state/uav_estimate", "position")])
def test_a_state_channel_comes_at_its_task_rate_and_decodes(live: dict[str, Any], topic: str, task: str) -> None:
    entry = live["topics"][topic]
    rate_hz = getattr(load_config(CONFIG).loops, task).rate_hz
    assert _rate(entry) == pytest.approx(rate_hz, rel=0.01)
    channel = entry["channel"]
    assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
    assert entry["decodeErrors"] == 0, entry["firstError"]
    message = entry["lastMessage"]
    assert message["valid"] is True and abs(message["stamp"] - int(entry["last"]) / 1e9) < 0.01
    if topic == "/state/arm_shape":
        assert "float64[6] w" in channel["schema"] and len(message["w"]) == 6
    else:
        assert len(message["quaternion"]) == 4 and len(message["position_m"]) == 3


def test_the_recording_stays_as_it_was(live: dict[str, Any]) -> None:
    """The scene's channels are served, not recorded; the file reads with the mcap library's own reader."""
    with open(live["recording"], "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}  # type: ignore[union-attr]
    assert "/state/arm_shape" in topics and "/uav/pose" in topics
    assert not any(topic.startswith("/live/") for topic in topics)
