"""The emulator's direct frame encoder gives encode_frame(frame_for(...))'s bytes, and raises as it does."""

from __future__ import annotations

import math
import random

import pytest

from aet_rt.sim.imu.device import ImuOutputs
from aet_rt.sim.imu.emulator import frame_bytes, frame_for
from protocols.errors import EncodeError
from protocols.witmotion import FrameType, encode_frame

KINDS = [FrameType(0x50 + n) for n in range(11)]


def _sample(rng: random.Random, scale: float = 1.0) -> ImuOutputs:
    def u(k: float) -> float:
        return rng.uniform(-k, k) * scale

    q = [u(1.0) for _ in range(4)]
    return ImuOutputs(
        rng.uniform(0.0, 1e4), (u(16.0), u(16.0), u(16.0)), (u(2000.0), u(2000.0), u(2000.0)),
        (u(360.0), u(360.0), u(360.0)), (q[0], q[1], q[2], q[3]),
        (round(u(30000.0)), round(u(30000.0)), round(u(30000.0))), rng.uniform(-40.0, 85.0), u(100.0),
    )  # fmt: skip


def test_same_bytes_as_the_builders() -> None:
    rng = random.Random(1)
    for _ in range(3000):
        s = _sample(rng)
        for kind in KINDS:
            assert frame_bytes(kind, s) == encode_frame(frame_for(kind, s))


def test_edges_same_bytes() -> None:
    unit = ImuOutputs(0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (180.0, -180.0, 0.0), (1.0, -1.0, 0.0, 0.0),
                     (0, 0, 0), 25.0, 0.0)  # fmt: skip
    for kind in KINDS:
        assert frame_bytes(kind, unit) == encode_frame(frame_for(kind, unit))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 17.0, -16.5])
def test_what_the_builders_refuse_is_refused(bad: float) -> None:
    s = ImuOutputs(0.0, (bad, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0, 0, 0), 25.0, 0.0)
    with pytest.raises(EncodeError):
        encode_frame(frame_for(FrameType.ACCELERATION, s))
    with pytest.raises(EncodeError):
        frame_bytes(FrameType.ACCELERATION, s)
