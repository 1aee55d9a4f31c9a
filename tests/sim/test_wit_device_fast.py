"""WitDevice's per-sample shortcuts give exactly what the plain forms give."""

from __future__ import annotations

import math
import random

from aet_rt.sim.wit_device import ImuSample, _mul, _mul_exp, _new_sample


def _exp(x: float, y: float, z: float) -> tuple[float, ...]:
    """exp([v]×) row-major (Rodrigues), as sample composed it before: the oracle of _mul_exp."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-12:
        A, B = 1.0 - a2 / 6.0, 0.5 - a2 / 24.0
    else:
        a = math.sqrt(a2)
        A, B = math.sin(a) / a, (1.0 - math.cos(a)) / a2
    bxy, bxz, byz = B * x * y, B * x * z, B * y * z
    return (
        1.0 - B * (y * y + z * z), bxy - A * z, bxz + A * y,
        bxy + A * z, 1.0 - B * (x * x + z * z), byz - A * x,
        bxz - A * y, byz + A * x, 1.0 - B * (x * x + y * y),
    )  # fmt: skip


def test_mul_exp_is_mul_of_exp_bit_for_bit() -> None:
    rng = random.Random(4)
    for k in range(5000):
        R = tuple(rng.uniform(-1.0, 1.0) for _ in range(9))
        scale = (1e-3, 1e-7, 1.0, 0.0)[k % 4]  # noise-sized, the series branch, large, zero
        v = [rng.gauss(0.0, 1.0) * scale for _ in range(3)]
        assert _mul_exp(R, *v) == _mul(R, _exp(*v))  # type: ignore[arg-type]


def test_new_sample_is_the_dataclass() -> None:
    args = (1.5, (0.1, 0.2, 1.0), (1.0, -2.0, 3.0), (10.0, -20.0, 170.0), (1.0, 0.0, 0.0, 0.0), (200, 0, -400),
            25.0, 2.0)  # fmt: skip
    s = _new_sample(*args)
    assert type(s) is ImuSample and s == ImuSample(*args) and hash(s) == hash(ImuSample(*args))
