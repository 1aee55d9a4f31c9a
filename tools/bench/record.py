"""Benchmark: cost per message of the two MCAP writers the recorder could use. Prints ONE JSON object.

The same messages, in the same process, alternating: ``mcap`` (the pure-Python writer of the MCAP project) and
``foxglove-sdk`` (``foxglove.open_mcap``: its Rust writer behind a Python channel). The mix is the recorder's:
raw link chunks (a few to a few tens of bytes, JSON with base64 data) and state records (a few hundred bytes of
JSON); both writers get bytes already encoded (the encoding is the same code whichever writer is used) and use
zstd chunks of ``--chunk-kib`` with a forced chunk end every ``--flush-every`` messages (the recorder ends a chunk
every 50 ms). Reported per writer: CPU µs per message (process CPU: the SDK may compress on threads of its own)
and wall µs per message on the calling thread, the median of ``--rounds``; the encoding's own cost for scale.

``recorder_sink``: the recorder's own writer side, whole — encoding and the SDK writer — on the batches a real
run hands over: a ``--sink-seconds`` virtual-clock run of ``configs/sim.yaml`` is recorded with the queue
replaced by a list (its batches kept), then those batches are written by a fresh ``McapSink`` ``--rounds``
times: CPU µs per message (median). With ``--baseline-root`` (another checkout, e.g. the commit before a
change) the same is measured there, in a child process of its own, for the same-run ratio.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import random
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]

SCHEMA = json.dumps({"type": "object"}).encode()
Message = tuple[int, int, bytes]  # channel index, log time ns, data


def messages(n: int, seed: int = 1) -> list[Message]:
    rng = random.Random(seed)
    out: list[Message] = []
    for i in range(n):
        t = i * 1e-4
        if i % 2:
            payload = bytes(rng.randrange(256) for _ in range(rng.choice((8, 14, 28, 44))))
            data = json.dumps({"t": t, "data": base64.b64encode(payload).decode()}).encode()
            out.append((i % 8, int(t * 1e9), data))
        else:
            record = {"stamp": t, "valid": True, "value": {"q": [rng.random() for _ in range(4)],
                                                           "rates": [rng.random() for _ in range(6)],
                                                           "flags": rng.randrange(64)}}
            out.append((8 + i % 8, int(t * 1e9), json.dumps(record).encode()))
    return out


def with_mcap(path: Path, msgs: list[Message], chunk: int, flush_every: int) -> None:
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=chunk, compression=CompressionType.ZSTD)
        writer.start()
        schema = writer.register_schema("bench", "jsonschema", SCHEMA)
        ids = [writer.register_channel(f"/c{i}", "json", schema) for i in range(16)]
        add = writer.add_message
        for k, (channel, t, data) in enumerate(msgs):
            add(ids[channel], t, data, t)
            if k % flush_every == flush_every - 1:
                writer.flush()
        writer.finish()


def with_foxglove(path: Path, msgs: list[Message], chunk: int, flush_every: int) -> None:
    import foxglove

    context = foxglove.Context()
    options = foxglove.mcap.MCAPWriteOptions(chunk_size=chunk, compression=foxglove.mcap.MCAPCompression.Zstd)
    writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=context, writer_options=options)
    schema = foxglove.Schema(name="bench", encoding="jsonschema", data=SCHEMA)
    channels = [foxglove.Channel(f"/c{i}", schema=schema, message_encoding="json", context=context)
                for i in range(16)]
    logs = [c.base.log for c in channels]
    for k, (channel, t, data) in enumerate(msgs):
        logs[channel](data, t)
        if k % flush_every == flush_every - 1:
            writer.flush()
    writer.close()


def encode_only(path: Path, msgs: list[Message], chunk: int, flush_every: int) -> None:
    for k, (_, t, _) in enumerate(msgs):
        json.dumps({"t": t * 1e-9, "data": base64.b64encode(b"0123456789abcd").decode(), "k": k}).encode()


def measure(fn: Callable[[Path, list[Message], int, int], None], msgs: list[Message], chunk: int,
            flush_every: int, directory: Path) -> tuple[float, float, int]:
    path = directory / "bench.mcap"
    cpu0, wall0 = time.process_time(), time.perf_counter()
    fn(path, msgs, chunk, flush_every)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    size = path.stat().st_size if path.exists() else 0
    return cpu / len(msgs) * 1e6, wall / len(msgs) * 1e6, size


def check_readable(path: Path, expected: int) -> bool:
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        return sum(1 for _ in make_reader(stream).iter_messages()) == expected


SINK_CHILD = """
import json, statistics, sys, tempfile, time
from pathlib import Path
root, seconds, rounds = Path(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
sys.path.insert(0, str(root))
from aet_rt.app import logwriter, mcap_sink
from aet_rt.app.main import main
from aet_rt.config import load_config
batches = []
def offer(self, item, *args, **kwargs):
    if self._what == "recording":
        batches.append(item)
        return True
    return real_offer(self, item, *args, **kwargs)
real_offer = logwriter.QueueWriter.offer
logwriter.QueueWriter.offer = offer
logwriter.QueueWriter.drain = lambda self, *a, **k: True
with tempfile.TemporaryDirectory() as tmp:
    assert main(["--config", str(root / "configs" / "sim.yaml"), "--virtual", "--duration", str(seconds),
                 "--log", tmp + "/log", "--record-dir", tmp]) == 0
    settings = load_config(root / "configs" / "sim.yaml").recording
    runs, messages = [], 0
    for k in range(rounds):
        (Path(tmp) / f"bench{k}.mcap").touch()
        sink = mcap_sink.McapSink(Path(tmp) / f"bench{k}.mcap", settings)
        cpu = time.process_time()
        for i in range(0, len(batches), 4):
            sink.write(batches[i:i + 4])
            if i % 12 == 8:
                sink.sync()  # every 50 ms of this run's ~4 batches / 20 ms
        sink.close()
        runs.append(time.process_time() - cpu)
        messages, size = sink.totals()["messages"], (Path(tmp) / f"bench{k}.mcap").stat().st_size
print(json.dumps({"messages": messages, "cpu_us_per_msg": round(statistics.median(runs) / messages * 1e6, 3),
                  "file_bytes": size}))
"""


def recorder_sink(root: Path, seconds: float, rounds: int) -> dict[str, Any]:
    import subprocess

    out = subprocess.run([sys.executable, "-c", SINK_CHILD, str(root), str(seconds), str(rounds)], cwd=root,
                         capture_output=True, text=True, check=True)
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--messages", type=int, default=100_000)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--chunk-kib", type=int, default=256)
    p.add_argument("--flush-every", type=int, default=500)
    p.add_argument("--sink-seconds", type=float, default=5.0)
    p.add_argument("--baseline-root", type=Path, help="another checkout: its recorder sink, measured the same way")
    p.add_argument("--sink-only", action="store_true", help="only the recorder_sink figures")
    a = p.parse_args()
    root = HERE.parents[1]
    sink = {"this": recorder_sink(root, a.sink_seconds, a.rounds)}
    if a.baseline_root is not None:
        sink["baseline"] = {"root": str(a.baseline_root),
                            **recorder_sink(a.baseline_root.resolve(), a.sink_seconds, a.rounds)}
        sink["this_over_baseline_cpu"] = round(sink["this"]["cpu_us_per_msg"] / sink["baseline"]["cpu_us_per_msg"],
                                               3)
    if a.sink_only:
        print(json.dumps({"bench": "record", "rounds": a.rounds, "recorder_sink": sink}))
        return
    msgs = messages(a.messages)
    writers: dict[str, Callable[[Path, list[Message], int, int], None]] = {
        "mcap": with_mcap, "foxglove_sdk": with_foxglove, "encode_only": encode_only}
    runs: dict[str, list[tuple[float, float, int]]] = {name: [] for name in writers}
    readable: dict[str, bool] = {}
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        for _ in range(a.rounds):
            for name, fn in writers.items():
                runs[name].append(measure(fn, msgs, a.chunk_kib * 1024, a.flush_every, directory))
                if name != "encode_only" and name not in readable:
                    readable[name] = check_readable(directory / "bench.mcap", len(msgs))
                (directory / "bench.mcap").unlink(missing_ok=True)
    out: dict[str, Any] = {"bench": "record", "messages": a.messages, "rounds": a.rounds,
                           "chunk_kib": a.chunk_kib, "flush_every": a.flush_every, "cpus": os.cpu_count()}
    for name, rs in runs.items():
        out[name] = {"cpu_us_per_msg": round(statistics.median(r[0] for r in rs), 3),
                     "wall_us_per_msg": round(statistics.median(r[1] for r in rs), 3),
                     "file_bytes": rs[0][2]}
        if name in readable:
            out[name]["mcap_reader_reads_all"] = readable[name]
    out["foxglove_over_mcap_cpu"] = round(out["foxglove_sdk"]["cpu_us_per_msg"] / out["mcap"]["cpu_us_per_msg"], 3)
    out["recorder_sink"] = sink
    print(json.dumps(out))


if __name__ == "__main__":
    main()
