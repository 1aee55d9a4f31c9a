"""aet-run --check: a summary for a valid config, every reason for a refused one."""

from __future__ import annotations

from pathlib import Path

import pytest

from aet_rt.app.check import check_config

from .helpers import CONFIGS, EXAMPLES, write


def test_check_summary_of_sim() -> None:
    ok, report = check_config(CONFIGS / "sim.yaml")
    assert ok
    assert "mode: built-in simulation" in report
    assert "id   1 s1_r" in report and "IMU disk 3" in report
    rows = {
        line.split()[0]: line.split()
        for line in report.splitlines()
        if line.startswith("  ") and line.split()[0] in {"ekf", "speed", "tension", "geometric", "position", "publish"}
    }
    assert rows["speed"][1:3] == ["500", "2"] and rows["tension"][1:3] == ["200", "5"]
    assert rows["publish"][2] == "32"
    assert "devices.servo_bus: the 500 Hz servo cycle needs" in report and "— fits" in report


def test_check_summary_of_hil() -> None:
    ok, report = check_config(CONFIGS / "hil.yaml")
    assert ok and "hardware-in-the-loop" in report and "no wire limit" in report


@pytest.mark.parametrize("example", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.name)
def test_every_example_is_refused(example: Path) -> None:
    ok, report = check_config(example)
    assert not ok and "REFUSED" in report
    assert f"{example}:" in report  # each issue carries file:line


def test_check_lists_all_problems(tmp_path: Path) -> None:
    path = write(tmp_path, "c.yaml", "devices:\n  servo_bus:\n    baud: 500000\nlogging:\n  level: LOUD\n")
    ok, report = check_config(path)
    assert not ok and "logging.level" in report
    path = write(tmp_path, "d.yaml", "devices:\n  servo_bus:\n    baud: 500000\n", extends=EXAMPLES / "imu_9600.yaml")
    ok, report = check_config(path)
    assert not ok and "REFUSED (2 problem(s))" in report
