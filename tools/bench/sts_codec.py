"""Benchmark of the STS codec: parser feed rate and encode rate. Prints one JSON object.

Stream: a long bus-side capture of status packets (six servos, L=6 replies as in the 500 Hz cycle, and L=8),
a noise byte every ~50 frames and a corrupted frame every ~500, fed in chunks of several sizes. Resync cost: the
same replies between bursts of line noise rich in ``FF`` (false headers), fed in 16-byte reads; reports the frames
recovered, the parse rate and how many bytes after its end a good frame is reported (a false header's LEN holds
the hunt until that many bytes have arrived).
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

# tools/bench/protocols.py is named like the package: keep this directory off the import path, the repo on it.
_HERE = _Path(__file__).resolve().parent
_sys.path[:] = [p for p in _sys.path if _Path(p or ".").resolve() != _HERE]
_sys.path.insert(0, str(_HERE.parents[1]))

import json
import random
import time
from collections.abc import Callable

from protocols.stream import Located
from protocols.sts import (
    BusParser,
    HostParser,
    ServoError,
    StatusPacket,
    StsDissector,
    encode_status,
    sync_read_registers,
    sync_write_registers,
    write_register,
)

N_FRAMES = 60_000


def _status_stream(rng: random.Random) -> tuple[bytes, int]:
    out = bytearray()
    good = 0
    for k in range(N_FRAMES):
        data = bytes(rng.randrange(256) for _ in range(6 if k % 3 else 8))
        frame = bytearray(encode_status(StatusPacket(1 + k % 6, ServoError.NONE, data)))
        if k % 500 == 499:
            frame[6] ^= 0x01
        else:
            good += 1
        out += frame
        if k % 50 == 49:
            out.append(rng.randrange(256))
    return bytes(out), good


def _noisy_stream(rng: random.Random, n_frames: int = 4000) -> tuple[bytes, int]:
    out = bytearray()
    for k in range(n_frames):
        noise = bytes(0xFF if rng.random() < 0.3 else rng.randrange(256) for _ in range(rng.randrange(0, 24)))
        out += noise
        out += encode_status(StatusPacket(1 + k % 6, ServoError.NONE, bytes(rng.randrange(256) for _ in range(6))))
    return bytes(out), n_frames


def _resync(stream: bytes, chunk: int = 16) -> dict[str, float]:
    """Frames recovered from a noisy stream and how late (in bytes) each is reported, feeding ``chunk`` at a time."""
    delays: list[int] = []
    t0 = time.perf_counter()
    parser = BusParser()
    for i in range(0, len(stream), chunk):
        fed = min(i + chunk, len(stream))
        events = parser.feed_events(stream[i:fed])
        delays.extend(fed - (e.offset + len(e.raw)) for e in events if isinstance(e, Located))
    seconds = time.perf_counter() - t0
    return {
        "frames": len(delays),
        "bytes_per_s": round(len(stream) / seconds),
        "mean_delay_bytes": round(sum(delays) / max(1, len(delays)), 1),
        "max_delay_bytes": max(delays, default=0),
    }


def _best(run: Callable[[], int], repeat: int = 3) -> tuple[float, int]:
    """Best wall time of ``repeat`` runs and the count the run returned."""
    times, count = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        count = run()
        times.append(time.perf_counter() - t0)
    return min(times), count


def _feed_rate(stream: bytes, chunk: int, factory: Callable[[], BusParser | HostParser], events: bool) -> float:
    def run() -> int:
        parser = factory()
        feed = parser.feed_events if events else parser.feed
        return sum(len(feed(stream[i : i + chunk])) for i in range(0, len(stream), chunk))

    seconds, frames = _best(run)
    return frames / seconds


def _encode_rate(encode: Callable[[int], bytes], n: int = 30_000) -> float:
    seconds, _ = _best(lambda: sum(len(encode(i)) for i in range(n)))
    return n / seconds


def main() -> None:
    rng = random.Random(3032)
    stream, good = _status_stream(rng)
    result: dict[str, object] = {"frames_in_stream": good, "stream_bytes": len(stream)}
    for chunk in (64, 512, 4096):
        result[f"bus_feed_frames_per_s_chunk{chunk}"] = round(_feed_rate(stream, chunk, BusParser, False))
    result["bus_feed_events_frames_per_s_chunk4096"] = round(_feed_rate(stream, 4096, BusParser, True))
    speeds = {i: 0.5 * i for i in range(1, 7)}
    host = b"".join(
        sync_write_registers("goal_speed", speeds)
        + sync_read_registers(range(1, 7), "present_position", "present_load")
        for _ in range(20_000)
    )
    result["host_feed_frames_per_s_chunk4096"] = round(_feed_rate(host, 4096, HostParser, False))
    result["encode_sync_write_6_goal_speeds_per_s"] = round(
        _encode_rate(lambda i: sync_write_registers("goal_speed", speeds))
    )
    result["encode_write_register_per_s"] = round(_encode_rate(lambda i: write_register(1 + i % 6, "goal_speed", 1.0)))
    status = StatusPacket(1, ServoError.NONE, bytes(6))
    result["encode_status_per_s"] = round(_encode_rate(lambda i: encode_status(status)))
    part = stream[: len(stream) // 10]
    seconds, records = _best(lambda: len(StsDissector("bus").feed(part)), repeat=1)
    result["dissector_records_per_s"] = round(records / seconds)
    noisy, sent = _noisy_stream(random.Random(253))
    resync = _resync(noisy)
    result["resync_frames_sent"] = sent
    result.update({f"resync_{key}": value for key, value in resync.items()})
    result["goal_feed_frames_per_s"] = 300_000
    print(json.dumps(result))


if __name__ == "__main__":
    main()
