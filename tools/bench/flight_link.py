"""FlightLink hot paths: setpoint send (build + convert + encode + write) and telemetry receive (decode + convert +
publish into the state). Prints ONE JSON object.

usage: PYTHONPATH=. python tools/bench/flight_link.py [--frames 20000]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path

# tools/bench/protocols.py would shadow the protocols package (the script's directory comes first on sys.path)
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from pymavlink.dialects.v20 import all as mavlink

from aet_rt.config.devices import FlightBoardConfig
from aet_rt.devices.flight_link import FlightLink
from aet_rt.runtime import RealClock
from aet_rt.state import StateStore
from aet_rt.transport import ByteStream, MemoryLink


async def main(frames: int) -> dict[str, float]:
    wire = await MemoryLink("bench_flight").open()

    async def connect() -> ByteStream:
        return wire.host

    cfg = FlightBoardConfig(link="memory:bench_flight", baud=None, message_intervals={"RAW_IMU": 1000.0})
    link = FlightLink(cfg, StateStore(), RealClock(), connect=connect)
    link._link = wire.host  # serve without the run() tasks: only the paths under test
    t0 = time.perf_counter()
    for i in range(frames):
        link.send_attitude_target([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.1 * (i % 3)], 0.5)
    send_us = (time.perf_counter() - t0) / frames * 1e6

    board = mavlink.MAVLink(None, 1, 1)
    out = {"send_attitude_target_us": round(send_us, 2)}
    for name, encode in (
        ("RAW_IMU", lambda i: board.raw_imu_encode(i, 10, -20, -1000, 1, 2, 3, 0, 0, 0)),
        ("ATTITUDE_QUATERNION", lambda i: board.attitude_quaternion_encode(i, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3)),
    ):
        data = b"".join(encode(i).pack(board) for i in range(frames))
        t0 = time.perf_counter()
        msgs = link.codec.feed(data)
        now = link._clock.now()
        for msg in msgs:
            link._dispatch(msg, now)
        out[f"receive_{name.lower()}_us"] = round((time.perf_counter() - t0) / frames * 1e6, 2)
    out["frames"] = frames
    out["bad_values"] = link.counters["bad_values"]
    link._link = None
    await wire.close()
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=20000)
    args = parser.parse_args()
    print(json.dumps(asyncio.run(main(args.frames))))
