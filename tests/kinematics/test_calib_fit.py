"""Calibration fit on real logs: held-out segments improve on the ideal map; priors; sign audit; YAML block."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from aet_rt.config.calibration import LOG_CONVENTIONS, ArmCalibration
from aet_rt.kinematics.calibration import FitData, Summary, fit_calibration, tilt_errors_deg
from aet_rt.kinematics.calibration_audit import audit_signs
from aet_rt.kinematics.calibration_errors import CalibrationError, FitError
from aet_rt.kinematics.calibration_run import authors_solver, block_mask
from aet_rt.kinematics.calibration_yaml import replace_calibration
from aet_rt.kinematics.logs import load_log
from aet_rt.kinematics.motor_map import gain_matrix
from tests.external import authors_file

RADIUS = (25.0, 25.0, 25.0)


def test_fit_on_even_blocks_beats_ideal_on_odd_blocks() -> None:
    data = FitData.from_log(load_log(authors_file("1-")))
    train, test = data.rows(block_mask(data.t_s, 10.0, False)), data.rows(block_mask(data.t_s, 10.0, True))
    res = fit_calibration([train], LOG_CONVENTIONS, RADIUS, "map", step=20)
    before = Summary.of(tilt_errors_deg(LOG_CONVENTIONS, RADIUS, test)).mean
    after = Summary.of(tilt_errors_deg(res.calibration, RADIUS, test)).mean
    assert after.mean() < before.mean() - 2.0
    assert np.all(after < before + 0.5)
    assert res.n_parameters == 10 and np.all(np.isfinite(res.std)) and np.all(res.std > 0)


def test_unexcited_parameters_stay_at_their_prior() -> None:
    """File 7 never drives motors 2, 3 and 6: their radii must not wander from the starting value."""
    data = FitData.from_log(load_log(authors_file("7-")))
    base = authors_solver()
    res = fit_calibration([data], base, RADIUS, "gains", step=10)
    start = [m.effective_radius_mm for s in base.sections for m in s.motors]
    got = [m.effective_radius_mm for s in res.calibration.sections for m in s.motors]
    for j in (1, 2, 5):
        assert got[j] == pytest.approx(start[j], abs=0.3)
    assert any(abs(got[j] - start[j]) > 0.3 for j in (0, 3, 4))  # the driven ones do move


def test_audit_finds_a_reversed_column() -> None:
    log = load_log(authors_file("7-"))
    assert audit_signs(authors_solver(), RADIUS, log) == ()
    D = log.D_mm.copy()
    D[:, 4] *= -1.0
    from dataclasses import replace

    assert audit_signs(authors_solver(), RADIUS, replace(log, D_mm=D)) == (4,)


def test_unknown_model_and_empty_data() -> None:
    with pytest.raises(FitError, match="unknown model"):
        fit_calibration([FitData.from_log(load_log(authors_file("7-")))], LOG_CONVENTIONS, RADIUS, "nope")
    with pytest.raises(FitError, match="no data"):
        fit_calibration([], LOG_CONVENTIONS, RADIUS)


VEHICLE = """# The AET vehicle.
vehicle:
  name: aet
  arm:
    sections:  # three equal sections
      - {length_mm: 211.0, tendon_radius_mm: 25.0}
  # Written by aet-calibrate.
  calibration: {}
  motors:
    travel_limit_mm: 60.0     # keep this comment
"""


def test_yaml_block_replaced_in_place(tmp_path: Path) -> None:
    cal = authors_solver()
    out = replace_calibration(VEHICLE, cal)
    assert "# keep this comment" in out and "# three equal sections" in out and "# Written by aet-calibrate." in out
    tree = yaml.safe_load(out)
    assert tree["vehicle"]["motors"] == {"travel_limit_mm": 60.0}
    back = ArmCalibration.model_validate(tree["vehicle"]["calibration"])
    np.testing.assert_allclose(gain_matrix(back, 0.025), gain_matrix(cal, 0.025), rtol=1e-9, atol=1e-12)
    assert replace_calibration(out, cal) == out  # idempotent
    again = replace_calibration(out, LOG_CONVENTIONS)
    assert ArmCalibration.model_validate(yaml.safe_load(again)["vehicle"]["calibration"]) == LOG_CONVENTIONS
    added = replace_calibration("vehicle:\n  name: aet\nother: 1\n", cal)
    assert yaml.safe_load(added)["other"] == 1 and "calibration" in yaml.safe_load(added)["vehicle"]
    with pytest.raises(CalibrationError, match="vehicle"):
        replace_calibration("name: x\n", cal)


def test_calibration_model_refuses_bad_values() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        ArmCalibration.model_validate({"sections": [{"motors": [{"sign": 2}, {}]}, {}, {}]})
    with pytest.raises(ValidationError):
        ArmCalibration.model_validate({"imu_delay_s": 3.0})
    with pytest.raises(ValidationError):
        ArmCalibration.model_validate({"bogus": 1})
