"""Generate tools/captures/mavlink_flight.bin: 6 s of a MAVLink 2 flight link, both directions interleaved.

The autopilot (1, 1, PX4) streams HEARTBEAT 1 Hz, SCALED_IMU 100 Hz, ATTITUDE_QUATERNION 50 Hz and ODOMETRY
30 Hz of a hovering vehicle swaying a few degrees; the companion computer (1, 191) sends HEARTBEAT 1 Hz,
SET_ATTITUDE_TARGET 50 Hz, and COMMAND_LONG (arm, set offboard mode) answered by COMMAND_ACK. One frame is
corrupted on the wire (a flipped bit) and one autopilot frame is lost (a sequence gap). Seeded: the same
bytes every run. Usage: ``python tools/captures/make_mavlink_capture.py [OUT]``.
"""

from __future__ import annotations

import math
import random
import sys
from pathlib import Path
from typing import Any

from protocols.mavlink import MavlinkCodec, dialect

SEED = 20240611
DURATION_S = 6.0
OUT = Path(__file__).with_name("mavlink_flight.bin")
CORRUPT_AT_S = 2.5  # first SCALED_IMU at or after this time has one bit flipped
LOSE_AT_S = 4.0  # first ATTITUDE_QUATERNION at or after this time never reaches the wire


def _quaternion(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy]


def _sway(t: float) -> tuple[float, float, float]:
    return 0.05 * math.sin(2 * math.pi * 0.7 * t), 0.04 * math.sin(2 * math.pi * 0.45 * t + 1.0), 0.3


def _autopilot(t: float, kind: str, rng: random.Random) -> Any:
    roll, pitch, yaw = _sway(t)
    ms = int(t * 1000)
    if kind == "HEARTBEAT":
        return dialect.MAVLink_heartbeat_message(2, 12, 0x81 if t > 1.2 else 0x01, 393216 if t > 1.5 else 65536, 4, 3)
    if kind == "SCALED_IMU":
        g = 1000.0  # mG
        acc = [int(-g * math.sin(pitch) + rng.gauss(0, 8)), int(g * math.sin(roll) + rng.gauss(0, 8)),
               int(-g * math.cos(roll) * math.cos(pitch) + rng.gauss(0, 8))]
        gyro = [int(1000 * 0.05 * 2 * math.pi * 0.7 * math.cos(2 * math.pi * 0.7 * t) + rng.gauss(0, 3)),
                int(1000 * 0.04 * 2 * math.pi * 0.45 * math.cos(2 * math.pi * 0.45 * t + 1.0) + rng.gauss(0, 3)),
                int(rng.gauss(0, 3))]
        return dialect.MAVLink_scaled_imu_message(ms, *acc, *gyro, 210, -40, 390, 3650)
    if kind == "ATTITUDE_QUATERNION":
        q = _quaternion(roll, pitch, yaw)
        return dialect.MAVLink_attitude_quaternion_message(ms, *q, 0.22 * math.cos(4.4 * t), 0.11, 0.0, [0.0] * 4)
    q = _quaternion(roll, pitch, yaw)
    return dialect.MAVLink_odometry_message(
        int(t * 1e6), 1, 8, 0.02 * math.sin(t), -0.01 * t, -1.5 + 0.01 * math.sin(3 * t), q,
        0.02 * math.cos(t), -0.01, 0.03 * math.cos(3 * t), 0.01, 0.0, 0.0, [math.nan] + [0.0] * 20,
        [math.nan] + [0.0] * 20, 0, 0, 100,
    )


def _companion(t: float, kind: str) -> Any:
    if kind == "HEARTBEAT":
        return dialect.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)  # onboard controller, no autopilot
    roll, pitch, yaw = _sway(t + 0.05)
    return dialect.MAVLink_set_attitude_target_message(int(t * 1000), 1, 1, 0x07, _quaternion(-roll, -pitch, yaw),
                                                       0.0, 0.0, 0.0, 0.58)


def _schedule() -> list[tuple[float, int, str]]:
    """(time, priority, what) for every frame; priority orders frames that fall on the same instant."""
    rates = [("ap", "HEARTBEAT", 1.0), ("ap", "SCALED_IMU", 100.0), ("ap", "ATTITUDE_QUATERNION", 50.0),
             ("ap", "ODOMETRY", 30.0), ("cc", "HEARTBEAT", 1.0), ("cc", "SET_ATTITUDE_TARGET", 50.0)]
    events = []
    for i, (who, kind, hz) in enumerate(rates):
        for k in range(int(DURATION_S * hz)):
            events.append((k / hz + 0.0005 * i, i, f"{who}:{kind}"))
    for t, what in [(1.0, "cc:ARM"), (1.004, "ap:ACK_ARM"), (1.5, "cc:OFFBOARD"), (1.504, "ap:ACK_OFFBOARD")]:
        events.append((t, 9, what))
    return sorted(events)


def generate() -> bytes:
    rng = random.Random(SEED)
    autopilot, companion = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    out = bytearray()
    corrupted = lost = False
    for t, _, what in _schedule():
        who, kind = what.split(":")
        if what == "cc:ARM":
            msg = dialect.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0)
        elif what == "cc:OFFBOARD":
            msg = dialect.MAVLink_command_long_message(1, 1, 176, 0, 1.0, 6.0, 0, 0, 0, 0, 0)
        elif kind.startswith("ACK_"):
            msg = dialect.MAVLink_command_ack_message(400 if kind == "ACK_ARM" else 176, 0, 0, 0, 1, 191)
        else:
            msg = _autopilot(t, kind, rng) if who == "ap" else _companion(t, kind)
        frame = bytearray((autopilot if who == "ap" else companion).encode(msg))
        if kind == "SCALED_IMU" and t >= CORRUPT_AT_S and not corrupted:
            frame[14] ^= 0x08
            corrupted = True
        if kind == "ATTITUDE_QUATERNION" and t >= LOSE_AT_S and not lost:
            lost = True
            continue
        out += frame
    return bytes(out)


if __name__ == "__main__":
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else OUT
    path.write_bytes(generate())
    print(f"{path}: {path.stat().st_size} bytes")
