"""Generate ``sts_bus.bin``: a synthetic one-wire STS bus capture, built with ``protocols.sts`` encoders.

The bytes are what the host's RX pin hears on a half-duplex bus at 1 Mbps, 500 Hz control cycles: the host's
own SYNC_WRITE of six goal speeds and SYNC_READ of present position/speed/load (L=6, its echo), then the six
replies in request order. The tendon motors follow phase-shifted sine speeds; positions integrate them.
Now and then a noise byte sits between frames, and one reply has a flipped bit (checksum error).
Deterministic: a fixed seed. Decode with ``StsDissector(None)`` / ``aet-decode``.

    python tools/captures/make_sts_capture.py [OUT]
"""

from __future__ import annotations

import math
import random
import sys
from pathlib import Path

from protocols.sts import (
    RAD_PER_STEP,
    ServoError,
    StatusPacket,
    encode_status,
    encode_value,
    sync_read_registers,
    sync_write_registers,
)

SEED = 3032
CYCLES = 300
RATE_HZ = 500.0
IDS = (1, 2, 3, 4, 5, 6)
NOISE_EVERY = 37  # cycles between noise bytes
CORRUPT_CYCLE = 137
CORRUPT_SERVO = 4
SPEED_AMPLITUDE = 2.0  # rad/s at the reel
SPEED_FREQUENCY = 0.5  # Hz
DEFAULT_OUT = Path(__file__).with_name("sts_bus.bin")


def _reply(servo_id: int, position: float, speed: float, load: float) -> bytes:
    data = encode_value("present_position", position) + encode_value("present_speed", speed)
    data += encode_value("present_load", load)
    return encode_status(StatusPacket(servo_id, ServoError.NONE, data))


def build(seed: int = SEED, cycles: int = CYCLES) -> bytes:
    """The whole capture."""
    rng = random.Random(seed)
    dt = 1.0 / RATE_HZ
    position = {i: 2048 * RAD_PER_STEP for i in IDS}
    out = bytearray()
    request = sync_read_registers(IDS, "present_position", "present_load")
    for k in range(cycles):
        t = k * dt
        goal = {i: SPEED_AMPLITUDE * math.sin(2 * math.pi * SPEED_FREQUENCY * t + i * math.pi / 3) for i in IDS}
        out += sync_write_registers("goal_speed", goal)
        out += request
        for i in IDS:
            speed = goal[i] + rng.gauss(0.0, 0.02)
            position[i] += speed * dt
            load = max(-1.0, min(1.0, 0.15 * goal[i] + rng.gauss(0.0, 0.01)))
            reply = bytearray(_reply(i, position[i], speed, load))
            if k == CORRUPT_CYCLE and i == CORRUPT_SERVO:
                reply[7] ^= 0x10
            out += reply
        if k % NOISE_EVERY == NOISE_EVERY - 1:
            out.append(rng.randrange(256))
    return bytes(out)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0]) if args else DEFAULT_OUT
    data = build()
    path.write_bytes(data)
    print(f"{path}: {len(data)} bytes, {CYCLES} cycles")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
