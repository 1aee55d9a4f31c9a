"""configs/sim_fast.yaml: sim.yaml at half its sensor, physics and speed-loop rates, and nothing else changed."""

from __future__ import annotations

from typing import Any

from aet_rt.app.check import check_config
from aet_rt.config import load_config

from .helpers import CONFIGS


def _without_rates(cfg: Any) -> dict[str, Any]:
    d: dict[str, Any] = cfg.model_dump()
    for imu in d["devices"]["imus"]:
        imu.pop("output_rate_hz")
    d["devices"]["flight_board"]["message_intervals"].pop("SCALED_IMU")
    d["devices"]["odometry"].pop("rate_hz")
    d["loops"]["speed"].pop("rate_hz")
    d["sim"].pop("physics_hz")
    return d


def test_fast_profile_halves_the_rates_of_sim_yaml() -> None:
    sim, fast = load_config(CONFIGS / "sim.yaml"), load_config(CONFIGS / "sim_fast.yaml")
    assert [i.output_rate_hz / 2 for i in sim.devices.imus] == [i.output_rate_hz for i in fast.devices.imus]
    board_sim, board_fast = sim.devices.flight_board, fast.devices.flight_board
    assert board_fast.message_intervals["SCALED_IMU"] == board_sim.message_intervals["SCALED_IMU"] / 2
    assert fast.devices.odometry.rate_hz == sim.devices.odometry.rate_hz / 2
    assert fast.loops.speed.rate_hz == sim.loops.speed.rate_hz / 2
    assert fast.sim.physics_hz == sim.sim.physics_hz / 2
    assert _without_rates(fast) == _without_rates(sim)  # every other setting is sim.yaml's


def test_fast_profile_passes_the_checks() -> None:
    ok, report = check_config(CONFIGS / "sim_fast.yaml")
    assert ok, report
