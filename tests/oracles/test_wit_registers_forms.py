"""WitDevice's register mirror against tests.oracles.wit_registers, bit for bit, saturation included."""

from __future__ import annotations

import numpy as np

from aet_rt.sim.imu.device import ImuOutputs, WitDevice
from tests.oracles.wit_registers import data_registers


def _random_sample(rng: np.random.Generator, scale: float) -> ImuOutputs:
    q = rng.normal(size=4)
    q = q / np.linalg.norm(q)
    return ImuOutputs(
        float(rng.uniform(0, 10)),
        tuple(rng.normal(0.0, 8.0 * scale, 3).tolist()),  # type: ignore[arg-type]
        tuple(rng.normal(0.0, 1000.0 * scale, 3).tolist()),  # type: ignore[arg-type]
        tuple(rng.uniform(-400.0, 400.0, 3).tolist()),  # type: ignore[arg-type]
        tuple((q if rng.random() < 0.9 else np.array([1.0, 0.0, 0.0, 0.0])).tolist()),  # type: ignore[arg-type]
        tuple(int(m) for m in rng.integers(-40000, 40000, 3)),  # type: ignore[arg-type]
        float(rng.normal(25.0, 200.0 * scale)),
        0.0,
    )


def test_the_stored_words_are_the_plain_forms_bit_for_bit() -> None:
    rng = np.random.default_rng(9)
    device = WitDevice(np.random.default_rng(0))
    for k in range(2000):
        sample = _random_sample(rng, 0.5 if k % 2 else 3.0)  # every other one far past the int16 range
        device._store(sample)
        for register, word in data_registers(sample).items():
            assert device._registers[register] == word, (register, sample)
