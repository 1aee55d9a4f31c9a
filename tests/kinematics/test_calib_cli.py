"""``aet-calibrate`` end to end on the authors' logs (a cheap one-parameter model to keep it quick)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from aet_rt.config.calibration import ArmCalibration
from aet_rt.kinematics.calibrate_cli import main
from tests.external import authors_file


def test_holdout_report_and_write(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    vehicle = tmp_path / "vehicle.yaml"
    vehicle.write_text("# top comment\nvehicle:\n  name: aet  # the name\n  calibration: {}\n", encoding="utf-8")
    fit, held = authors_file("1-"), authors_file("7-")
    rc = main([str(fit), "--holdout", str(held), "--model", "delay", "--step", "40", "--write", str(vehicle)])
    out = capsys.readouterr().out
    assert rc == 0
    assert f"held out {held.name}" in out and "authors' logged" in out and "calibrated" in out
    assert "1 parameters" in out and "imu_delay_s" in out
    text = vehicle.read_text(encoding="utf-8")
    assert "# top comment" in text and "# the name" in text
    cal = ArmCalibration.model_validate(yaml.safe_load(text)["vehicle"]["calibration"])
    assert cal.fit is not None and cal.fit.held_out == (held.name,) and cal.fit.fitted_from == (fit.name,)
    assert cal.fit.n_parameters == 1 and "imu_delay_s" in cal.fit.std
    assert cal.fit.held_out_mean_deg is not None and cal.fit.authors_mean_deg is not None


def test_bad_log_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("Time (s),length_1 (mm)\n0,0\n", encoding="utf-8")
    assert main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert "missing columns" in err and "length_2" in err


def test_unknown_model_rejected_by_argparse() -> None:
    with pytest.raises(SystemExit):
        main(["x.csv", "--model", "nonsense"])
