"""Cross-check against an independent reader: the PyPI ``witmotion`` package (storborg/witmotion, 0.0.1.dev0).

That package decodes 0x50–0x54 and 0x59 (`witmotion.protocol`) and frames them with its own receive state machine
(`witmotion.IMU._rxloop`), which we drive from a fake serial port. Known differences, not compared:
its time frame adds 1970 to the year and 1 to month/day (the SDK says 20YY and 1-based), its g is 9.8 (we compare
in g), and its resync drops the whole candidate after a bad checksum (so only streams without false headers are
compared frame for frame).
"""

from __future__ import annotations

import importlib.util
import random
from collections import defaultdict
from pathlib import Path

import pytest

from protocols.witmotion import (
    AccelerationFrame,
    AngleFrame,
    AngularRateFrame,
    MagneticFrame,
    QuaternionFrame,
    WitFrame,
    WitParser,
    acceleration_frame,
    angle_frame,
    angular_rate_frame,
    encode_frame,
    magnetic_frame,
    quaternion_frame,
)
from tests.external import require_module

witmotion = require_module("witmotion")
from witmotion import protocol as ref  # noqa: E402

VECTORS = [
    "55 51 00 04 00 FE 00 08 C4 09 7D",
    "55 52 66 06 CD FC 01 00 C4 09 AA",
    "55 53 00 40 00 E0 FF 7F EB 46 77",
    "55 59 00 40 00 C0 00 20 00 E0 AE",
    "55 59 9C 7F 6F 03 AF FE 32 09 23",
]


class FakeSerial:
    """Just enough of pyserial for IMU._rxloop: reads from a buffer, then asks the loop to stop."""

    def __init__(self, imu: object, data: bytes) -> None:
        self.imu = imu
        self.data = data
        self.pos = 0

    def read(self, size: int = 1) -> bytes:
        chunk = self.data[self.pos : self.pos + size]
        self.pos += len(chunk)
        if not chunk:
            self.imu.should_exit = True  # type: ignore[attr-defined]
        return chunk


def reference_messages(data: bytes) -> list[object]:
    imu = object.__new__(witmotion.IMU)
    imu.should_exit = False
    imu.ser = FakeSerial(imu, data)
    got: list[object] = []
    imu.subscribers = defaultdict(list, {None: [got.append]})
    imu._rxloop()
    return got


def assert_same(ours: WitFrame, theirs: object) -> None:
    if isinstance(ours, AccelerationFrame):
        assert isinstance(theirs, ref.AccelerationMessage)
        assert tuple(a / ref.G for a in theirs.a) == pytest.approx(ours.acceleration_g, abs=1e-12)
        assert theirs.temp_celsius == ours.temperature_c
    elif isinstance(ours, AngularRateFrame):
        assert isinstance(theirs, ref.AngularVelocityMessage)
        assert theirs.w == pytest.approx(ours.rate_dps, abs=1e-12)
    elif isinstance(ours, AngleFrame):
        assert isinstance(theirs, ref.AngleMessage)
        assert (theirs.roll, theirs.pitch, theirs.yaw) == pytest.approx(ours.angles_deg, abs=1e-12)
        assert theirs.version & 0xFFFF == ours.version
    elif isinstance(ours, MagneticFrame):
        assert isinstance(theirs, ref.MagneticMessage)
        assert theirs.mag == ours.field_lsb and theirs.temp_celsius == ours.temperature_c
    elif isinstance(ours, QuaternionFrame):
        assert isinstance(theirs, ref.QuaternionMessage)
        assert theirs.q == pytest.approx(ours.quaternion, abs=1e-12)
    else:  # pragma: no cover - only the kinds above are generated
        raise AssertionError(ours)


def test_reference_vectors_decode_the_same() -> None:
    data = bytes.fromhex(" ".join(VECTORS))
    ours = WitParser().feed(data)
    theirs = reference_messages(data)
    assert len(ours) == len(theirs) == 5
    for a, b in zip(ours, theirs, strict=True):
        assert_same(a, b)


def test_body_parsers_agree_on_every_vector() -> None:
    for h in VECTORS:
        wire = bytes.fromhex(h)
        cls = ref.receive_messages[wire[1]]
        assert cls.compute_checksum(wire[2:10]) == wire[10]
        assert_same(WitParser().feed(wire)[0], cls.parse(wire[2:10]))


def _random_stream(seed: int, count: int) -> tuple[bytes, int]:
    rng = random.Random(seed)
    frames: list[WitFrame] = []
    for _ in range(count):
        k = rng.randrange(5)
        if k == 0:
            frames.append(acceleration_frame(tuple(rng.uniform(-15.9, 15.9) for _ in range(3)), rng.uniform(-40, 80)))
        elif k == 1:
            frames.append(angular_rate_frame(tuple(rng.uniform(-1999, 1999) for _ in range(3)), rng.uniform(0, 50)))
        elif k == 2:
            frames.append(angle_frame(tuple(rng.uniform(-179.9, 179.9) for _ in range(3)), rng.randrange(65536)))
        elif k == 3:
            frames.append(magnetic_frame(tuple(rng.randrange(-32768, 32768) for _ in range(3))))
        else:
            frames.append(quaternion_frame(tuple(rng.uniform(-1, 1) for _ in range(4))))
    data = bytearray()
    for f in frames:
        data += encode_frame(f)
        if rng.random() < 0.1:  # noise without 0x55, which both resync rules skip identically
            data += bytes(rng.choice([b for b in range(256) if b != 0x55]) for _ in range(rng.randrange(1, 6)))
    return bytes(data), len(frames)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_streams_decode_the_same(seed: int) -> None:
    data, count = _random_stream(seed, 400)
    ours = WitParser().feed(data)
    theirs = reference_messages(data)
    assert len(ours) == len(theirs) == count
    for a, b in zip(ours, theirs, strict=True):
        assert_same(a, b)


def test_false_header_costs_the_reference_a_frame_but_not_us() -> None:
    # documents why resync slides one byte: the reference drops a whole candidate and the real frame with it
    data = b"\x55" + bytes.fromhex(VECTORS[0]) + bytes.fromhex(VECTORS[1])
    assert len(WitParser().feed(data)) == 2
    assert len(reference_messages(data)) < 2


def test_real_capture_decodes_the_same() -> None:
    # the WTGAHRS2 frames of test_wit_real_capture.py; the reference skips the kinds it does not know
    spec = importlib.util.spec_from_file_location(
        "wit_real_capture", Path(__file__).with_name("test_wit_real_capture.py")
    )
    assert spec is not None and spec.loader is not None
    real = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(real)
    ours = [f for f in WitParser().feed(real.DATA) if type(f).__name__ in KNOWN_TO_REFERENCE]
    theirs = reference_messages(real.DATA)
    assert len(ours) == len(theirs) == 10
    for a, b in zip(ours, theirs, strict=True):
        assert_same(a, b)


KNOWN_TO_REFERENCE = {"AccelerationFrame", "AngularRateFrame", "AngleFrame", "MagneticFrame", "QuaternionFrame"}
