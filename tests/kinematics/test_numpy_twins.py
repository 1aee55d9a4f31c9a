"""The float helpers give bit for bit what numpy gives."""

from __future__ import annotations

import itertools
import math
import random

import numpy as np

from aet_rt.kinematics.numpy_twins import clip_float, cross3

EDGES = [-0.0, 0.0, math.nan, math.inf, -math.inf, 1.0, -1.0, 0.5, 2.0, 5e-324, -5e-324, 1e308, -1e308]


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1.0, a) == math.copysign(1.0, b))


def test_clip_float_is_numpys_clip_on_edges_and_random_values() -> None:
    rng = random.Random(7)
    cases = [c for c in itertools.product(EDGES, repeat=3) if c[1] <= c[2]]
    for _ in range(5000):
        lo, hi = sorted(rng.uniform(-3, 3) for _ in range(2))
        cases.append((rng.choice([rng.uniform(-4, 4), lo, hi, -0.0]), lo, hi))
    for x, lo, hi in cases:
        got = clip_float(x, lo, hi)
        assert _same(got, float(np.clip(x, lo, hi))), (x, lo, hi)
        assert _same(got, float(np.array([x] * 9).clip(lo, hi)[4])), (x, lo, hi)  # the vector loop too


def test_cross3_is_numpys_cross() -> None:
    rng = np.random.default_rng(3)
    vectors = [rng.normal(size=3) * 10.0 ** rng.integers(-8, 8) for _ in range(3000)]
    vectors += [np.array(v) for v in itertools.product([0.0, -0.0, 1.0, math.inf, math.nan], repeat=3)]
    for a, b in zip(vectors, reversed(vectors), strict=True):
        with np.errstate(invalid="ignore"):  # inf − inf: numpy warns, floats do not; the values are the same
            want = np.cross(a, b)
        got = cross3(a, b)
        assert got.dtype == want.dtype and got.shape == (3,)
        assert all(_same(float(g), float(w)) for g, w in zip(got, want, strict=True)), (a, b)
    assert np.array_equal(cross3((1.0, 2.0, 3.0), [4.0, 5.0, 6.0]), np.cross([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]))
