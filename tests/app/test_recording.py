"""The flight recorder: what a short virtual-clock run leaves, read back with the ``mcap`` library's own reader."""

from __future__ import annotations

import base64
import errno
import functools
import json
import threading
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from aet_rt.app import mcap_sink
from aet_rt.app.main import main
from aet_rt.app.recording import BATCH_MESSAGES, Recorder
from aet_rt.config import load_config
from aet_rt.config.recording import RecordingConfig
from aet_rt.runtime import RealClock
from aet_rt.transport.memory import MemoryEndpoint
from protocols.sts.parser import BusParser, HostParser

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "configs" / "sim.yaml"
DURATION_S = 2.0


def _messages(path: Path) -> dict[str, list[tuple[Any, Any]]]:
    out: dict[str, list[tuple[Any, Any]]] = defaultdict(list)
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            out[channel.topic].append((schema, message))
    return out


def _json(messages: list[tuple[Any, Any]]) -> list[dict[str, Any]]:
    return [json.loads(m.data) for _, m in messages]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, list[tuple[Any, Any]]], dict[str, bytes]]:
    """A 2 s run, recorded; beside it, what every memory endpoint of the servo bus was handed (an observer of
    its own, as the golden fingerprints tap them)."""
    directory = tmp_path_factory.mktemp("rec")
    seen: dict[str, bytearray] = defaultdict(bytearray)
    deliver = MemoryEndpoint._deliver

    def observed(endpoint: MemoryEndpoint, chunk: Any) -> None:
        if endpoint.name.startswith("memory:servo_bus"):
            for data in [chunk] if isinstance(chunk, bytes) else [d for _, d in chunk]:
                seen[endpoint.role] += data
        deliver(endpoint, chunk)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(MemoryEndpoint, "_deliver", observed)
        assert main(["--config", str(SIM), "--virtual", "--duration", str(DURATION_S), "--log",
                     str(directory / "log"), "--record-dir", str(directory)]) == 0
    [path] = directory.glob("*.mcap")
    return _messages(path), {role: bytes(data) for role, data in seen.items()}


def test_every_channel_is_there(recorded: Any) -> None:
    messages, _ = recorded
    expected = {"/run/start", "/run/summary", "/log", "/events/modes", "/scheduler/stats", "/uav/pose",
                *(f"/raw/{d}/{way}" for d in ("servo_bus", "imu1", "imu2", "imu3", "flight_board", "odometry")
                  for way in ("rx",)),
                "/raw/servo_bus/tx", "/raw/flight_board/tx",
                *(f"/state/{f}" for f in ("uav_imu", "uav_attitude", "uav_estimate", "arm_shape",
                                          "motor_displacement", "tendon_setpoint", "reel_torque_setpoint",
                                          "servo_command", "odometry", "flight_board", "servos/0", "servos/5",
                                          "end_disks/0", "end_disks/2", "health/servo_bus", "health/imu1"))}
    assert expected <= set(messages), sorted(expected - set(messages))
    log_schema = messages["/log"][0][0]
    assert (log_schema.name, log_schema.encoding) == ("foxglove.Log", "protobuf")
    assert messages["/uav/pose"][0][0].name == "foxglove.PoseInFrame"


def test_raw_servo_bytes_are_the_bytes_on_the_wire(recorded: Any) -> None:
    """The host's sent bytes are what the servos' end got; its received bytes, what reached it (echo and
    replies); both decode to whole frames."""
    messages, seen = recorded
    sent = b"".join(base64.b64decode(m["data"]) for m in _json(messages["/raw/servo_bus/tx"]))
    got = b"".join(base64.b64decode(m["data"]) for m in _json(messages["/raw/servo_bus/rx"]))
    assert sent == seen["device"]
    assert got == seen["host"]
    instructions = HostParser().feed(sent)
    assert len(instructions) >= 0.99 * len(messages["/raw/servo_bus/tx"])
    assert len(BusParser().feed(got)) > len(instructions)  # six replies to a sync read


@pytest.mark.parametrize(("field", "rate_hz"), [("servo_command", 500), ("reel_torque_setpoint", 200),
                                                ("tendon_setpoint", 100)])
def test_state_channels_at_their_write_rate(recorded: Any, field: str, rate_hz: float) -> None:
    messages, _ = recorded
    count = len(messages[f"/state/{field}"])
    assert abs(count - rate_hz * DURATION_S) <= 0.02 * rate_hz * DURATION_S + 2, count
    records = _json(messages[f"/state/{field}"])
    stamps = [r["stamp"] for r in records]
    assert stamps == sorted(stamps) and all(isinstance(r["valid"], bool) for r in records)


def test_start_and_summary(recorded: Any) -> None:
    messages, _ = recorded
    [start] = _json(messages["/run/start"])
    cfg = load_config(SIM)
    assert cfg.sim is not None
    assert start["config"] == cfg.model_dump(mode="json")
    assert start["seed"] == cfg.sim.seed and start["version"] and start["machine"]
    [summary] = _json(messages["/run/summary"])
    assert summary["messages_dropped"] == 0 and summary["duration_s"] == pytest.approx(DURATION_S, abs=0.1)


class _StuckSink:
    """A sink whose first write waits until released: the queue behind it fills."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.items = 0

    def write(self, items: list[object]) -> int:
        self.release.wait(10.0)
        self.items += sum(sum(1 for x in batch if type(x) is tuple) for batch in items)  # type: ignore[attr-defined]
        return len(items)

    def sync(self) -> None:
        return None

    def close(self) -> None:
        return None

    def abandon(self) -> None:
        return None

    def totals(self) -> dict[str, Any]:
        return {"bytes": 0, "messages": self.items}


class _Clock:
    now = staticmethod(RealClock.now)


def test_a_full_queue_drops_and_counts_never_waits(tmp_path: Path) -> None:
    sink = _StuckSink()
    recorder = Recorder(tmp_path / "r.mcap", RecordingConfig(queue_messages=1024), _Clock(), lambda: sink)
    recorder.sink = recorder.writer.sink = sink
    channel = recorder.channel("/x", "json")
    n = BATCH_MESSAGES * 20
    for i in range(n):
        recorder.put(channel, {"i": i})  # returns at once even though the writer is stuck
    assert recorder.dropped > 0
    sink.release.set()
    summary = recorder.finish()
    assert summary["messages_dropped"] == recorder.dropped
    assert sink.items == n + 1 - recorder.dropped  # the summary message included


def _log_lines(path: Path) -> list[str]:
    return [line.split("] ", 1)[1] for line in path.read_text(encoding="utf-8").splitlines()]


def test_a_write_error_stops_only_the_recording(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    args = ["--config", str(SIM), "--virtual", "--duration", "1.5"]
    assert main([*args, "--log", str(tmp_path / "plain.log"), "--no-record"]) == 0
    budget = [300_000]

    def disk_full(n: int) -> OSError | None:
        budget[0] -= n
        return OSError(errno.ENOSPC, "No space left on device") if budget[0] < 0 else None

    monkeypatch.setattr(mcap_sink, "McapSink", functools.partial(mcap_sink.McapSink, fail=disk_full))
    assert main([*args, "--log", str(tmp_path / "full.log"), "--record-dir", str(tmp_path)]) == 0
    full = _log_lines(tmp_path / "full.log")
    stops = [line for line in full if "recording write failed" in line]
    assert len(stops) == 1 and "ENOSPC" in stops[0] and "flight and failsafes go on" in stops[0]
    assert [line for line in full if line not in stops] == _log_lines(tmp_path / "plain.log")
    assert Counter(p.suffix for p in tmp_path.iterdir())[".mcap"] == 1
