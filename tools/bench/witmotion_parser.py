"""Throughput of WitParser.feed on a long realistic stream; prints one JSON object.

Stream: acceleration, angular rate, angle and quaternion frames at 200 Hz (a slowly rotating, vibrating IMU),
with a few bytes of line noise every ~50 frames and a corrupted byte every ~200 frames; fed in 64-byte chunks
(what a 230400-baud UART read returns at ~2.8 ms intervals) and in one big chunk.
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

# tools/bench/protocols.py is named like the package: keep this directory off the import path, the repo on it.
_HERE = _Path(__file__).resolve().parent
_sys.path[:] = [p for p in _sys.path if _Path(p or ".").resolve() != _HERE]
_sys.path.insert(0, str(_HERE.parents[1]))

import json
import math
import random
import statistics
import time

from protocols.witmotion import (
    WitParser,
    acceleration_frame,
    angle_frame,
    angular_rate_frame,
    encode_frame,
    quaternion_frame,
)


def realistic_stream(seconds: float, seed: int = 7) -> tuple[bytes, int]:
    rng = random.Random(seed)
    out = bytearray()
    frames = 0
    for k in range(int(seconds * 200)):
        t = k / 200.0
        roll, pitch, yaw = 20 * math.sin(0.3 * t), 10 * math.cos(0.2 * t), (30 * t) % 360 - 180
        cr, sr = math.cos(math.radians(roll) / 2), math.sin(math.radians(roll) / 2)
        q = (cr, sr, 0.0, 0.0)
        acc = (rng.gauss(0, 0.05), rng.gauss(0, 0.05), 1 + rng.gauss(0, 0.05))
        gyro = (rng.gauss(0, 2), rng.gauss(0, 2), 30 + rng.gauss(0, 2))
        for frame in (
            acceleration_frame(acc),
            angular_rate_frame(gyro),
            angle_frame((roll, pitch, yaw)),
            quaternion_frame(q),
        ):
            chunk = bytearray(encode_frame(frame))
            if rng.random() < 0.005:
                chunk[rng.randrange(11)] ^= 1 << rng.randrange(8)
            else:
                frames += 1
            out += chunk
        if rng.random() < 0.02:
            out += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 6)))
    return bytes(out), frames


def rate(data: bytes, chunk: int, repeats: int = 5) -> tuple[float, int]:
    samples = []
    got = 0
    for _ in range(repeats):
        parser = WitParser()
        t0 = time.perf_counter()
        got = 0
        for i in range(0, len(data), chunk):
            got += len(parser.feed(data[i : i + chunk]))
        samples.append(time.perf_counter() - t0)
    return got / statistics.median(samples), got


def main() -> None:
    data, clean = realistic_stream(120.0)
    r64, got = rate(data, 64)
    rbig, _ = rate(data, len(data))
    r11, _ = rate(data, 11, repeats=3)
    print(
        json.dumps(
            {
                "stream_bytes": len(data),
                "frames_expected_min": clean,
                "frames_decoded": got,
                "frames_per_s_chunk64": round(r64),
                "frames_per_s_one_chunk": round(rbig),
                "frames_per_s_chunk11": round(r11),
                "goal_frames_per_s": 300000,
            }
        )
    )


if __name__ == "__main__":
    main()
