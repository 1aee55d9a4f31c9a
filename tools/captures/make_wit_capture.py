"""Generate the small WitMotion capture files used by tests and by ``aet-decode`` examples (fixed seed).

* ``wit_stream.bin`` — an IMU stream: acceleration, angular rate and angle frames at 200 Hz for 3 s from a
  swaying end disk, with line noise (a few random bytes now and then, some of them 0x55) and a few frames with
  a flipped bit.
* ``wit_modbus.bin`` — an RS485 wire, both directions interleaved: the host polls addresses 0x50, 0x51, 0x52
  round robin (12 registers from 0x34: acc, gyro, mag, angle), with one unlock/set-rate/save write sequence,
  one missing reply, one reply with a corrupted byte and one exception reply.

Run: ``PYTHONPATH=. python tools/captures/make_wit_capture.py`` (rewrites both files next to this script).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from pathlib import Path

from protocols.witmotion import (
    ExceptionResponse,
    ModbusFrame,
    ReadRequest,
    ReadResponse,
    WitFrame,
    WriteRequest,
    WriteResponse,
    acceleration_frame,
    angle_frame,
    angular_rate_frame,
    encode_frame,
)

HERE = Path(__file__).resolve().parent
SEED = 20261214
STREAM_SECONDS = 3.0
RATE_HZ = 200


@dataclass(frozen=True)
class Capture:
    data: bytes
    frames: list[object]  # what a correct decoder finds, in order
    corrupted: int  # frames deliberately damaged


def _disk_state(t: float, rng: random.Random) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    roll = 25.0 * math.sin(2 * math.pi * 0.4 * t)
    pitch = 15.0 * math.sin(2 * math.pi * 0.25 * t + 0.7)
    yaw = (40.0 * t + 180.0) % 360.0 - 180.0
    droll = 25.0 * 2 * math.pi * 0.4 * math.cos(2 * math.pi * 0.4 * t)
    dpitch = 15.0 * 2 * math.pi * 0.25 * math.cos(2 * math.pi * 0.25 * t + 0.7)
    r, p = math.radians(roll), math.radians(pitch)
    g_body = (-math.sin(p), math.sin(r) * math.cos(p), math.cos(r) * math.cos(p))
    acc = tuple(g + rng.gauss(0.0, 0.01) for g in g_body)
    rate = (droll + rng.gauss(0, 0.3), dpitch + rng.gauss(0, 0.3), 40.0 + rng.gauss(0, 0.3))
    return acc, rate, (roll, pitch, yaw)


def make_stream(seed: int = SEED) -> Capture:
    rng = random.Random(seed)
    data = bytearray()
    truth: list[object] = []
    corrupted = 0
    for k in range(int(STREAM_SECONDS * RATE_HZ)):
        acc, rate, angles = _disk_state(k / RATE_HZ, rng)
        frames: list[WitFrame] = [
            acceleration_frame((acc[0], acc[1], acc[2]), 31.5 + rng.gauss(0, 0.05)),
            angular_rate_frame((rate[0], rate[1], rate[2]), 31.5),
            angle_frame((angles[0], angles[1], angles[2]), version=0x46EB),
        ]
        for frame in frames:
            wire = bytearray(encode_frame(frame))
            if rng.random() < 0.004:
                wire[rng.randrange(2, 11)] ^= 1 << rng.randrange(8)
                corrupted += 1
            else:
                truth.append(frame)
            data += wire
        if rng.random() < 0.02:
            data += bytes(rng.choice((0x55, 0x00, 0xFF, rng.randrange(256))) for _ in range(rng.randrange(1, 6)))
    return Capture(bytes(data), truth, corrupted)


def _reply_values(rng: random.Random, address: int, t: float) -> tuple[int, ...]:
    acc, rate, angles = _disk_state(t + address, rng)
    acc_raw = [round(a / 16 * 32768) for a in acc]
    rate_raw = [round(w / 2000 * 32768) for w in rate]
    mag_raw = [rng.randrange(-400, 400) for _ in range(3)]
    ang_raw = [max(-32768, min(32767, round(a / 180 * 32768))) for a in angles]
    return tuple(acc_raw + rate_raw + mag_raw + ang_raw)


def make_modbus(seed: int = SEED) -> Capture:
    rng = random.Random(seed + 1)
    data = bytearray()
    truth: list[object] = []
    corrupted = 0

    def put(frame: ModbusFrame) -> None:
        data.extend(frame.encode())
        truth.append(frame)

    polls = 3 * 60
    for k in range(polls):
        address = 0x50 + k % 3
        request = ReadRequest(address, 0x34, 12)
        put(request)
        if k == 40:  # the IMU at 0x51 never answers this poll (host times out and moves on)
            continue
        if k == 77:
            put(ExceptionResponse(address, 0x03, 0x02))
            continue
        reply = ReadResponse(address, _reply_values(rng, address, k / 150.0), start=0x34)
        if k == 101:
            wire = bytearray(reply.encode())
            wire[rng.randrange(3, len(wire))] ^= 0x04
            data.extend(wire)
            corrupted += 1
            continue
        put(reply)
        if k == 120:
            for write in (WriteRequest(0x52, 0x69, 0xB588), WriteRequest(0x52, 0x03, 0x0B), WriteRequest(0x52, 0, 0)):
                put(write)
                put(WriteResponse(write.address, write.register, write.value))
    return Capture(bytes(data), truth, corrupted)


def main() -> None:
    (HERE / "wit_stream.bin").write_bytes(make_stream().data)
    (HERE / "wit_modbus.bin").write_bytes(make_modbus().data)


if __name__ == "__main__":
    main()
