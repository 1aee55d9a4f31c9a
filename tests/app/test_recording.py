"""The flight recorder: what a short virtual-clock run leaves, read back with the ``mcap`` library's own reader;
its CDR channels decoded by the MCAP project's ROS 2 decoder (``mcap-ros2-support``), not by our code."""

from __future__ import annotations

import dataclasses
import errno
import functools
import json
import math
import threading
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from aet_rt.app import mcap_sink
from aet_rt.app.main import main
from aet_rt.app.record_schemas import state_cdr
from aet_rt.app.recording import BATCH_MESSAGES, Recorder
from aet_rt.config import load_config
from aet_rt.config.recording import RecordingConfig
from aet_rt.runtime import RealClock
from aet_rt.state import Stamped, StateStore, records
from aet_rt.transport.memory import MemoryEndpoint
from protocols.sts.parser import BusParser, HostParser

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "configs" / "sim.yaml"
DURATION_S = 2.0


Messages = dict[str, list[tuple[Any, Any, Any]]]  # topic → (schema, channel, message) …


def _messages(path: Path) -> Messages:
    out: Messages = defaultdict(list)
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            out[channel.topic].append((schema, channel, message))
    return out


def _json(messages: list[tuple[Any, Any, Any]]) -> list[dict[str, Any]]:
    return [json.loads(m.data) for _, _, m in messages]


_ROS2 = Ros2DecoderFactory()


def _decoded(messages: list[tuple[Any, Any, Any]]) -> list[Any]:
    """CDR messages decoded by mcap-ros2-support from the schema text in the file."""
    out = []
    for schema, channel, message in messages:
        decode = _ROS2.decoder_for(channel.message_encoding, schema)
        assert decode is not None, (channel.topic, channel.message_encoding, schema.encoding)
        out.append(decode(message.data))
    return out


Recorded = tuple[Messages, dict[str, bytes], dict[str, list[Stamped[Any]]]]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    """A 2 s run, recorded; beside it, what every memory endpoint of the servo bus was handed and every write the
    state store made (observers of their own, as the golden fingerprints tap them)."""
    directory = tmp_path_factory.mktemp("rec")
    seen: dict[str, bytearray] = defaultdict(bytearray)
    writes: dict[str, list[Stamped[Any]]] = defaultdict(list)
    deliver = MemoryEndpoint._deliver
    write = StateStore._write

    def store_write(store: StateStore, slot: int, key: Any, value: Any, stamp: float, valid: bool) -> None:
        write(store, slot, key, value, stamp, valid)
        writes[key.attr if key.index is None else f"{key.attr}/{key.index}"].append(store._cells[slot])

    def observed(endpoint: MemoryEndpoint, chunk: Any) -> None:
        if endpoint.name.startswith("memory:servo_bus"):
            for data in [chunk] if isinstance(chunk, bytes) else [d for _, d in chunk]:
                seen[endpoint.role] += data
        deliver(endpoint, chunk)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(MemoryEndpoint, "_deliver", observed)
        mp.setattr(StateStore, "_write", store_write)
        assert main(["--config", str(SIM), "--virtual", "--duration", str(DURATION_S), "--log",
                     str(directory / "log"), "--record-dir", str(directory)]) == 0
    [path] = directory.glob("*.mcap")
    return _messages(path), {role: bytes(data) for role, data in seen.items()}, dict(writes)


def test_every_channel_is_there(recorded: Any) -> None:
    messages, _, _ = recorded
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
    for topic in ("/raw/servo_bus/rx", "/state/uav_imu", "/state/servos/0", "/state/arm_shape"):
        schema, channel, _ = messages[topic][0]
        assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr"), topic
    for topic in ("/state/health/servo_bus", "/state/flight_board", "/run/start", "/events/modes"):
        schema, channel, _ = messages[topic][0]
        assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json"), topic


def _same(recorded: Any, stored: Any) -> bool:
    """A decoded field equals the store's: floats bit for bit (NaN as NaN), arrays flattened row by row."""
    if isinstance(stored, np.ndarray):
        return np.asarray(recorded, dtype=np.float64).tobytes() == stored.ravel().tobytes()
    if isinstance(stored, float):
        return isinstance(recorded, float) and np.float64(recorded).tobytes() == np.float64(stored).tobytes()
    return type(recorded) is type(stored) and recorded == stored  # bool, int


def test_every_state_write_decodes_to_what_the_store_held(recorded: Any) -> None:
    """Every CDR state channel: as many messages as the store made writes, in order, each field equal (decoded by
    mcap-ros2-support from the schema in the file); the JSON ones (text, enums, mappings) stamp and flag equal."""
    messages, _, writes = recorded
    cdr_topics = [t for t in writes if state_cdr(type(writes[t][0].value)) is not None]
    assert {"uav_imu", "uav_estimate", "arm_shape", "servos/3", "end_disks/1", "reel_torque_setpoint",
            "servo_command", "motor_displacement", "odometry"} <= set(cdr_topics)
    for topic in cdr_topics:
        decoded = _decoded(messages[f"/state/{topic}"])
        assert len(decoded) == len(writes[topic]), topic
        for got, cell in zip(decoded, writes[topic], strict=True):
            assert got.stamp == cell.stamp and got.valid is cell.valid, topic
            for f in dataclasses.fields(cell.value):
                assert _same(getattr(got, f.name), getattr(cell.value, f.name)), (topic, f.name)
    for topic in set(writes) - set(cdr_topics):
        got_json = _json(messages[f"/state/{topic}"])
        assert [(m["stamp"], m["valid"]) for m in got_json] == [(c.stamp, c.valid) for c in writes[topic]], topic


def test_the_cdr_layout_is_aligned_as_cdr_says() -> None:
    """Independently of the decoder: offsets counted after the 4-byte header, each field on its own size."""
    codec = state_cdr(records.ServoFeedback)
    assert codec is not None
    data = codec.encode(Stamped(records.ServoFeedback(1.5, -2.0, 0.25, 12.0, 40.0, 0x21, True), 7.0, True))
    assert data[:4] == b"\x00\x01\x00\x00" and len(data) == codec.size == 4 + 8 + 1 + 7 + 5 * 8 + 8 + 1
    body = data[4:]
    assert np.frombuffer(body[0:8], "<f8")[0] == 7.0 and body[8] == 1 and body[9:16] == bytes(7)
    assert np.frombuffer(body[16:56], "<f8").tolist() == [1.5, -2.0, 0.25, 12.0, 40.0]
    assert int.from_bytes(body[56:64], "little", signed=True) == 0x21 and body[64] == 1
    estimate = state_cdr(records.UavEstimate)
    assert estimate is not None and "float64[4] quaternion" in estimate.schema
    shape = state_cdr(records.ArmShape)
    assert shape is not None and "float64[6] w" in shape.schema  # (3, 2), row by row
    for kind in (records.DeviceHealth, records.FlightBoardStatus, records.ControlMode):
        assert state_cdr(kind) is None  # text, enums, mappings: JSON


def test_raw_servo_bytes_are_the_bytes_on_the_wire(recorded: Any) -> None:
    """The host's sent bytes are what the servos' end got; its received bytes, what reached it (echo and
    replies); both decode to whole frames."""
    messages, seen, _ = recorded
    tx, rx = _decoded(messages["/raw/servo_bus/tx"]), _decoded(messages["/raw/servo_bus/rx"])
    sent = b"".join(m.data for m in tx)
    got = b"".join(m.data for m in rx)
    assert all(m.t >= 0.0 for m in tx + rx) and any(not math.isnan(m.at) for m in rx)  # a burst's arrival instants
    assert sent == seen["device"]
    assert got == seen["host"]
    instructions = HostParser().feed(sent)
    assert len(instructions) >= 0.99 * len(messages["/raw/servo_bus/tx"])
    assert len(BusParser().feed(got)) > len(instructions)  # six replies to a sync read


@pytest.mark.parametrize(("field", "rate_hz"), [("servo_command", 500), ("reel_torque_setpoint", 200),
                                                ("tendon_setpoint", 100)])
def test_state_channels_at_their_write_rate(recorded: Any, field: str, rate_hz: float) -> None:
    messages, _, _ = recorded
    count = len(messages[f"/state/{field}"])
    assert abs(count - rate_hz * DURATION_S) <= 0.02 * rate_hz * DURATION_S + 2, count
    decoded = _decoded(messages[f"/state/{field}"])
    stamps = [r.stamp for r in decoded]
    assert stamps == sorted(stamps) and all(isinstance(r.valid, bool) for r in decoded)


def test_start_and_summary(recorded: Any) -> None:
    messages, _, _ = recorded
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
        self.items += sum(sum(1 for x in batch if x[0] != 0) for batch in items)  # type: ignore[attr-defined]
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
