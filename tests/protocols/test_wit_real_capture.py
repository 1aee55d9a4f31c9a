"""Frames from a real WitMotion WTGAHRS2 (IMU + barometer + GNSS), as published byte for byte in the README of
heyjdp/witmotion_WTGAHRS2_c_code_linux (the source of the real-capture quaternion of PROTOCOLS.md §2).

Nobody here wrote these bytes, so they check the checksum, the layouts and the scalings of the kinds our own
vectors do not cover (pressure, GNSS position/velocity/accuracy) against physics and against each other.
"""

from __future__ import annotations

import math

import pytest

from protocols.witmotion import (
    AccelerationFrame,
    AngleFrame,
    AngularRateFrame,
    GpsAccuracyFrame,
    GpsPositionFrame,
    GpsVelocityFrame,
    MagneticFrame,
    PressureFrame,
    QuaternionFrame,
    WitParser,
)

CAPTURE = """
55 51 32 00 69 00 01 08 10 0c 66
55 52 00 00 00 00 00 00 10 0c c3
55 53 1f 02 02 ff d6 05 eb 46 d6
55 54 cb 00 61 0a 31 ee 00 00 fe
55 56 6b 8a 01 00 c8 0b 00 00 74
55 57 c2 57 e4 13 63 2a 98 14 f5
55 58 18 01 ae 2e 00 00 00 00 a2
55 59 9c 7f 6f 03 af fe 32 09 23
55 5a 11 00 82 00 50 00 64 00 f6
55 51 32 00 6a 00 00 08 10 0c 66
55 52 00 00 00 00 00 00 10 0c c3
55 53 1e 02 02 ff d6 05 eb 46 d5
55 54 ca 00 7b 0a 29 ee 00 00 0f
55 56 6b 8a 01 00 c8 0b 00 00 74
55 57 c2 57 e4 13 64 2a 98 14 f6
55 58 18 01 ae 2e 00 00 00 00 a2
55 59 9c 7f 6f 03 af fe 32 09 23
55 5a 11 00 82 00 50 00 64 00 f6
"""
DATA = bytes.fromhex(CAPTURE)


@pytest.fixture(scope="module")
def frames() -> list[object]:
    parser = WitParser()
    out = parser.feed(DATA)
    assert parser.counters.checksum_errors == 0 and parser.counters.bytes_skipped == 0
    assert len(out) == 18
    return list(out)


def first(frames: list[object], cls: type) -> object:
    return next(f for f in frames if isinstance(f, cls))


def test_device_at_rest_reads_one_g(frames: list[object]) -> None:
    acc = first(frames, AccelerationFrame)
    assert isinstance(acc, AccelerationFrame)
    assert math.hypot(*acc.acceleration_g) == pytest.approx(1.0, abs=0.005)
    gyro = first(frames, AngularRateFrame)
    assert isinstance(gyro, AngularRateFrame)
    assert gyro.rate_dps == (0.0, 0.0, 0.0)
    # on this model the 4th word of the rate frame is the same temperature as the acceleration frame's
    assert gyro.aux_hundredths == acc.temperature_c == pytest.approx(30.88)


def test_angle_agrees_with_the_accelerometer(frames: list[object]) -> None:
    acc, ang = first(frames, AccelerationFrame), first(frames, AngleFrame)
    assert isinstance(acc, AccelerationFrame) and isinstance(ang, AngleFrame)
    roll, pitch, yaw = ang.angles_deg
    assert (roll, pitch, yaw) == pytest.approx((2.98, -1.40, 8.21), abs=0.01)
    ax, ay, az = acc.acceleration_g
    assert math.degrees(math.atan2(ay, az)) == pytest.approx(roll, abs=0.5)
    assert math.degrees(math.atan2(-ax, math.hypot(ay, az))) == pytest.approx(pitch, abs=0.5)
    assert ang.version == 18155  # what the author's program printed as VERS


def test_quaternion_is_the_angle_frame(frames: list[object]) -> None:
    q, ang = first(frames, QuaternionFrame), first(frames, AngleFrame)
    assert isinstance(q, QuaternionFrame) and isinstance(ang, AngleFrame)
    w, x, y, z = q.quaternion
    roll = math.degrees(math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = math.degrees(math.asin(2 * (w * y - z * x)))
    yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    assert (roll, pitch, yaw) == pytest.approx(ang.angles_deg, abs=0.05)


def test_barometer_pressure_and_height_agree(frames: list[object]) -> None:
    baro = first(frames, PressureFrame)
    assert isinstance(baro, PressureFrame)
    assert baro.pressure_pa == 100971.0 and baro.height_m == pytest.approx(30.16)
    # the standard atmosphere puts 100971 Pa at ~29 m: the two int32 fields are what their names say
    h_isa = 44330.0 * (1.0 - (baro.pressure_pa / 101325.0) ** (1 / 5.255))
    assert h_isa == pytest.approx(baro.height_m, abs=3.0)


def test_gnss_frames(frames: list[object]) -> None:
    pos = first(frames, GpsPositionFrame)
    assert isinstance(pos, GpsPositionFrame)
    # ddmm.mmmmm × 1e5 as the SDK decodes it; the author's own run printed LAT 34.919429
    assert pos.latitude_deg == pytest.approx(34 + 55.16643 / 60, abs=1e-9)
    assert pos.latitude_deg == pytest.approx(34.919429, abs=2e-4)
    assert pos.longitude_deg == pytest.approx(33 + 37.31778 / 60, abs=1e-9)
    vel = first(frames, GpsVelocityFrame)
    assert isinstance(vel, GpsVelocityFrame)
    assert (vel.height_m, vel.course_deg, vel.ground_speed_mps) == pytest.approx((28.0, 119.5, 0.0))
    acc = first(frames, GpsAccuracyFrame)
    assert isinstance(acc, GpsAccuracyFrame)
    assert acc.units() == {"satellites": 17, "pdop": 1.3, "hdop": 0.8, "vdop": 1.0}


def test_magnetometer_frame(frames: list[object]) -> None:
    mag = first(frames, MagneticFrame)
    assert isinstance(mag, MagneticFrame)
    assert mag.field_lsb == (203, 2657, -4559)
