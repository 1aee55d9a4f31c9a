"""WitDevice's per-sample shortcut for ImuOutputs gives exactly the dataclass."""

from __future__ import annotations

from aet_rt.sim.imu.device import ImuOutputs, _new_sample


def test_new_sample_is_the_dataclass() -> None:
    args = (1.5, (0.1, 0.2, 1.0), (1.0, -2.0, 3.0), (10.0, -20.0, 170.0), (1.0, 0.0, 0.0, 0.0), (200, 0, -400),
            25.0, 2.0)  # fmt: skip
    s = _new_sample(*args)
    assert type(s) is ImuOutputs and s == ImuOutputs(*args) and hash(s) == hash(ImuOutputs(*args))
