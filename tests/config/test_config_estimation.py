"""estimation.attitude.implementation: fast by default, filterpy only with an ekf task that can hold it."""

from __future__ import annotations

from pathlib import Path

import pytest

from aet_rt.config import ConfigError, load_config
from aet_rt.config.estimation import FILTERPY_EKF_BUDGET_US

from .helpers import CONFIGS, line_of, write


def test_the_default_is_the_fast_filter() -> None:
    assert load_config(CONFIGS / "sim.yaml").estimation.attitude.implementation == "fast"


def test_the_shipped_filterpy_config_loads_with_a_slower_ekf_that_fits() -> None:
    cfg = load_config(CONFIGS / "sim_filterpy.yaml")
    assert cfg.estimation.attitude.implementation == "filterpy"
    assert cfg.loops.ekf.rate_hz == 250 and cfg.loops.ekf.budget_us >= FILTERPY_EKF_BUDGET_US


def test_an_unknown_implementation_is_refused_by_name_and_line(tmp_path: Path) -> None:
    path = write(tmp_path, "bad.yaml", "estimation:\n  attitude:\n    implementation: scipy\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    (issue,) = info.value.issues
    assert issue.path == "estimation.attitude.implementation"
    assert "'fast' or 'filterpy'" in issue.message
    assert issue.line == line_of(path, "implementation")


def test_filterpy_with_the_fast_filters_budget_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "fp.yaml", "estimation: {attitude: {implementation: filterpy}}\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    messages = {i.path: i.message for i in info.value.issues}
    assert "filterpy EKF" in messages["loops.ekf.budget_us"]


def test_filterpy_at_1_khz_does_not_fit_the_task_table(tmp_path: Path) -> None:
    path = write(tmp_path, "fp.yaml", f"""
        estimation: {{attitude: {{implementation: filterpy}}}}
        loops:
          ekf: {{rate_hz: 1000, budget_us: {FILTERPY_EKF_BUDGET_US:g}}}
        """)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert [i.path for i in info.value.issues] == ["loops", "loops"]  # the core and the busiest tick
