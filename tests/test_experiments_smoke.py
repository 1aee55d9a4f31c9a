"""Each paper experiment runs for a tiny duration and writes finite JSON metrics and a PNG (no goal asserts)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.external import require_authors
from tools.experiments import com_moment, config_tracking, hover_arm_swing, tip_tracking, uav_trajectories

CASES: dict[str, tuple[Callable[[list[str]], int], list[str]]] = {
    "hover_arm_swing": (hover_arm_swing.main, ["--seconds", "1.0"]),
    "uav_trajectories": (uav_trajectories.main, ["--seconds", "1.0", "--arm-settle-s", "0.5",
                                                 "--shapes", "circle,rectangle"]),
    "tip_tracking": (tip_tracking.main, ["--seconds", "1.0"]),
    "config_tracking": (config_tracking.main, ["--seconds", "1.0"]),
    "com_moment": (com_moment.main, ["--seconds", "1.0"]),
}
NEEDS_AUTHORS_LOG = {"config_tracking": config_tracking.LOG.name, "com_moment": com_moment.LOG.name}


def numbers(x: Any) -> list[float]:
    if isinstance(x, dict):
        return [v for item in x.values() for v in numbers(item)]
    if isinstance(x, list):
        return [v for item in x for v in numbers(item)]
    if isinstance(x, float):
        return [x]
    return []


@pytest.mark.parametrize("name", list(CASES))
def test_experiment_writes_finite_metrics_and_plot(name: str, tmp_path: Path) -> None:
    if name in NEEDS_AUTHORS_LOG:
        require_authors(NEEDS_AUTHORS_LOG[name])
    main, argv = CASES[name]
    rc = main([*argv, "--out", str(tmp_path)])
    assert rc in (0, 1)
    metrics = json.loads((tmp_path / f"{name}.json").read_text())
    assert metrics["experiment"] == name
    assert metrics["architecture"] == "co-simulation, no byte layer"
    assert isinstance(metrics["goal_met"], bool)
    assert rc == (0 if metrics["goal_met"] else 1)
    values = numbers(metrics)
    assert values and all(math.isfinite(v) for v in values)
    png = (tmp_path / f"{name}.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 5000
