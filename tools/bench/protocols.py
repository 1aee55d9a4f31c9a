"""Protocol-layer throughput on one core; prints ONE JSON object.

Decode: frames/s of the stream parsers on long realistic streams with line noise and corrupted frames, fed in
chunks of a typical UART read: STS replies (``BusParser``), WitMotion stream (``WitParser``), WitMotion
Modbus-RTU (``ModbusParser``, both directions interleaved) and MAVLink (``MavlinkCodec.feed``), the last
beside bare pymavlink ``parse_buffer`` on the same bytes in the same run, alternating, so the ratio is fair.
Encode: STS SYNC_WRITE of six goal speeds, WitMotion commands, MAVLink SET_ATTITUDE_TARGET.
Goals: >= 300 000 frames/s for STS and WitMotion decode; MAVLink decode >= 0.9 x bare pymavlink.
Times are CPU seconds of this process (``time.process_time``): rates on one core, not disturbed by other
processes sharing the machine.
"""

from __future__ import annotations

import json
import math
import random
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
# This file is named like the package it measures: keep its own directory off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(ROOT))

from pymavlink.dialects.v20 import all as pymavlink_all

from protocols import mavlink, sts, witmotion

CHUNK = 256  # bytes per read: ~2.5 ms of a 1 Mbps bus, ~10 ms at 230400 baud
REPEATS = 5


def _noisy(frames: list[bytes], rng: random.Random, noise: float = 0.01, corrupt: float = 0.002) -> bytes:
    out = bytearray()
    for frame in frames:
        chunk = bytearray(frame)
        if rng.random() < corrupt:
            chunk[rng.randrange(len(chunk))] ^= 1 << rng.randrange(8)
        out += chunk
        if rng.random() < noise:
            out += rng.randbytes(rng.randrange(1, 5))
    return bytes(out)


def sts_replies(n: int, rng: random.Random) -> bytes:
    """Six servos answering SYNC_READ of position/speed/load (6 data bytes each)."""
    frames = []
    for k in range(n):
        servo = 1 + k % 6
        pos, speed, load = 2048 + int(800 * math.sin(k / 300)), int(600 * math.cos(k / 300)) & 0x7FFF, 120 + k % 50
        data = pos.to_bytes(2, "little") + speed.to_bytes(2, "little") + load.to_bytes(2, "little")
        frames.append(sts.encode_status(sts.StatusPacket(servo, sts.ServoError(0), data)))
    return _noisy(frames, rng)


def wit_stream(n: int, rng: random.Random) -> bytes:
    frames = []
    for k in range(n // 3):
        t = k / 200
        frames.append(witmotion.encode_frame(witmotion.acceleration_frame((rng.gauss(0, 0.05), 0.02, 1.0))))
        frames.append(witmotion.encode_frame(witmotion.angular_rate_frame((rng.gauss(0, 2), 1.0, 30.0))))
        frames.append(witmotion.encode_frame(witmotion.angle_frame((20 * math.sin(t), 10 * math.cos(t), 5.0))))
    return _noisy(frames, rng)


def modbus_stream(min_frames: int) -> bytes:
    """The Modbus capture (polls of three IMUs with its own faults) repeated to length."""
    capture = (ROOT / "tools" / "captures" / "wit_modbus.bin").read_bytes()
    per_copy = len(witmotion.ModbusParser(None).feed(capture))
    return capture * max(1, min_frames // per_copy)


def mavlink_stream(n: int, rng: random.Random) -> bytes:
    """Flight telemetry of the capture's mix (IMU, attitude, odometry, setpoints), with noise."""
    capture = (ROOT / "tools" / "captures" / "mavlink_flight.bin").read_bytes()
    frames = [e.raw for e in mavlink.MavlinkCodec(0, 0).feed_events(capture) if hasattr(e, "frame")]
    return _noisy((frames * (n // len(frames) + 1))[:n], rng)


def decode_rate(make: Callable[[], Any], data: bytes) -> tuple[float, int]:
    best: list[float] = []
    count = 0
    for _ in range(REPEATS):
        seconds, count = _seconds(make, data)
        best.append(seconds)
    return count / statistics.median(best), count


def _bare_pymavlink() -> Any:
    class Bare:
        def __init__(self) -> None:
            self.mav = pymavlink_all.MAVLink(None, 0, 0)
            self.mav.robust_parsing = True

        def feed(self, data: bytes) -> list[Any]:
            return [m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]

    return Bare()


def _seconds(make: Callable[[], Any], data: bytes) -> tuple[float, int]:
    """CPU seconds of this process (other processes' load on the 2 cores does not count) and frames."""
    parser = make()
    t0 = time.process_time()
    count = sum(len(parser.feed(data[i : i + CHUNK])) for i in range(0, len(data), CHUNK))
    return time.process_time() - t0, count


def mavlink_decode(data: bytes, rounds: int = 15) -> dict[str, Any]:
    """Alternate ours and bare round by round; compare the fastest round of each (least disturbed by load)."""
    ours, bare = [], []
    frames = bare_frames = 0
    for _ in range(rounds):
        seconds, bare_frames = _seconds(_bare_pymavlink, data)
        bare.append(seconds)
        seconds, frames = _seconds(lambda: mavlink.MavlinkCodec(0, 0), data)
        ours.append(seconds)
    return {
        "frames": frames,
        "bare_frames": bare_frames,
        "ours_frames_per_s": round(frames / min(ours)),
        "bare_pymavlink_frames_per_s": round(bare_frames / min(bare)),
        "ratio": round((frames / min(ours)) / (bare_frames / min(bare)), 3),
        "ratio_median_rounds": round(statistics.median(b / o for o, b in zip(ours, bare, strict=True)), 3),
    }


def encode_rate(fn: Callable[[int], bytes], n: int) -> float:
    samples = []
    for _ in range(REPEATS):
        t0 = time.process_time()
        for i in range(n):
            fn(i)
        samples.append(time.process_time() - t0)
    return n / statistics.median(samples)


def encoders() -> dict[str, float]:
    speeds = {servo: 0.5 * servo for servo in range(1, 7)}
    link = mavlink.MavlinkCodec(1, 191)
    target = mavlink.dialect.MAVLink_set_attitude_target_message(0, 1, 1, 0x07, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.6)
    return {
        "sts_sync_write_speeds_per_s": round(encode_rate(lambda i: sts.sync_write_registers("goal_speed", speeds),
                                                         20_000)),
        "wit_output_rate_command_per_s": round(encode_rate(lambda i: witmotion.encode_output_rate(200), 50_000)),
        "mavlink_set_attitude_target_per_s": round(encode_rate(lambda i: link.encode(target), 20_000)),
    }


def main() -> None:
    rng = random.Random(11)
    sts_data, wit_data = sts_replies(200_000, rng), wit_stream(200_000, rng)
    modbus_data, mav_data = modbus_stream(50_000), mavlink_stream(40_000, rng)
    sts_rate, sts_frames = decode_rate(sts.BusParser, sts_data)
    wit_rate, wit_frames = decode_rate(witmotion.WitParser, wit_data)
    modbus_rate, modbus_frames = decode_rate(lambda: witmotion.ModbusParser(None), modbus_data)
    mav = mavlink_decode(mav_data)
    result = {
        "chunk_bytes": CHUNK,
        "sts_bus_replies": {"frames": sts_frames, "frames_per_s": round(sts_rate), "goal": 300_000,
                            "meets_goal": sts_rate >= 300_000},
        "wit_stream": {"frames": wit_frames, "frames_per_s": round(wit_rate), "goal": 300_000,
                       "meets_goal": wit_rate >= 300_000},
        "wit_modbus": {"frames": modbus_frames, "frames_per_s": round(modbus_rate)},
        "mavlink_decode": {**mav, "goal_ratio": 0.9, "meets_goal": mav["ratio"] >= 0.9},
        "encode": encoders(),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
