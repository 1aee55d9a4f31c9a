"""Distal drag, bend hysteresis and the per-log IMU-turn audit (the calibration model of issue #5)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from aet_rt.config.calibration import ArmCalibration, SectionCalibration
from aet_rt.kinematics.calibration_audit import audit_imu_turns, audit_log
from aet_rt.kinematics.calibration_errors import KinematicsInputError
from aet_rt.kinematics.calibration_run import authors_solver
from aet_rt.kinematics.logs import load_log
from aet_rt.kinematics.motor_map import MotorMap, MotorMapFilter, bend_play, shape_from_log
from tests.external import authors_file

RADIUS = (25.0, 25.0, 25.0)


def _with(cal: ArmCalibration, **per_section: tuple[float, float, float]) -> ArmCalibration:
    secs = tuple(
        s.model_copy(update={k: v[i] for k, v in per_section.items()}) for i, s in enumerate(cal.sections)
    )
    return cal.model_copy(update={"sections": secs})


def test_drag_moves_bend_proximally_and_keeps_distal_tilt() -> None:
    base = authors_solver()
    dragged = _with(base, drag=(0.1, 0.2, 0.0))
    D = np.array([0.0, 0.0, 0.0, 0.0, 3.0, -2.0])  # a small section-3 bend only
    w0 = MotorMap.from_calibration(base, 0.025).shape_from_motors(D).w
    w1 = MotorMap.from_calibration(dragged, 0.025).shape_from_motors(D).w
    assert np.allclose(w0[:2], 0.0) and np.linalg.norm(w0[2]) > 0.05
    assert np.allclose(w1[1], 0.2 * w0[2]) and np.allclose(w1[2], 0.8 * w0[2])  # section 2 takes 20 %
    assert np.allclose(w1[0], 0.0)  # section 2's own tendons are idle: nothing drags section 1
    assert np.allclose(w1.sum(axis=0), w0.sum(axis=0))  # the distal disk's tilt (small angles) is unchanged
    # A section-2-only move: the section-3 motors follow it (cumulative readings), so "map" drags by the bend the
    # coupling term implies while "own" drags by section 3's own pull only.
    D2 = np.array([0.0, 0.0, 0.0, 10.0, 2.0, 0.0])
    own = MotorMap.from_calibration(dragged, 0.025).shape_from_motors(D2).w
    by_map = MotorMap.from_calibration(dragged.model_copy(update={"drag_from": "map"}), 0.025).shape_from_motors(D2).w
    plain = MotorMap.from_calibration(base, 0.025)
    o2, o3 = -(plain.G[2:4, 2:4] @ (D2[2:4] * 1e-3)), -(plain.G[4:, 4:] @ (D2[4:] * 1e-3))
    w_plain = plain.shape_from_motors(D2).w
    assert np.allclose(own[1] - w_plain[1], 0.2 * o3 - 0.1 * o2)  # takes from section 3, gives to section 1
    assert np.allclose(by_map[1] - w_plain[1], 0.2 * w_plain[2] - 0.1 * w_plain[1])
    assert not np.allclose(own, by_map)


@pytest.mark.parametrize("source", ["own", "map"])
@pytest.mark.parametrize("drag", [(0.0, 0.0, 0.0), (0.06, 0.12, 0.0), (-0.2, 0.3, 0.0)])
def test_round_trip_with_drag(drag: tuple[float, float, float], source: str) -> None:
    cal = _with(authors_solver(), drag=drag).model_copy(update={"drag_from": source})
    mm = MotorMap.from_calibration(cal, RADIUS[0] * 1e-3)
    rng = np.random.default_rng(3)
    D = rng.uniform(-20.0, 20.0, size=(50, 6))
    assert np.allclose(mm.motors_from_shape(mm.shape_from_motors(D)), D, atol=1e-9)


def test_play_holds_the_bend_until_pushed_past_it() -> None:
    rho = np.radians([2.0, 0.0, 1.0])
    t = np.linspace(0.0, 1.0, 201)
    w = np.zeros((t.size, 3, 2))
    w[:, :, 0] = np.radians(30.0) * np.sin(np.pi * t)[:, None]  # out to 30° and back to straight
    held = bend_play(w, rho)
    assert np.allclose(held[-1, 1], 0.0)  # no play: back to straight
    assert np.degrees(held[-1, 0, 0]) == pytest.approx(2.0, abs=1e-9)  # stays 2° bent, where it was pushed
    assert np.degrees(held[-1, 2, 0]) == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.linalg.norm(held - w, axis=-1) <= rho + 1e-12)


def test_stream_equals_batch_with_hysteresis_and_drag() -> None:
    log = load_log(authors_file("7-")).select(slice(0, 1500))
    cal = _with(authors_solver(), drag=(0.06, 0.12, 0.0), hysteresis_deg=(0.4, 1.2, 0.9))
    batch = shape_from_log(cal, 0.025, log.D_mm, log.t_s, align=False).w
    f = MotorMapFilter(cal, 0.025)
    dts = np.diff(log.t_s, prepend=log.t_s[0])
    stream = np.stack([f.update(d, float(dt)).w for d, dt in zip(log.D_mm, dts, strict=True)])
    assert np.allclose(stream, batch, atol=1e-12)
    plain = MotorMap.from_calibration(cal, 0.025).shape_from_motors(log.D_mm).w
    assert np.abs(stream - plain).max() > np.radians(0.5)  # the hysteresis acts
    f.reset()
    assert np.allclose(f.update(log.D_mm[200], 0.01).w, plain[200])


def test_audit_finds_a_turned_imu_and_not_on_clean_logs() -> None:
    log = load_log(authors_file("7-"))
    base = authors_solver()
    assert audit_log(base, RADIUS, log) == ((), ())
    pr = log.imu_pitch_roll_deg.copy()
    # the IMU on disk 3 turned by 180° about its axis: pitch → −pitch, roll → −roll (gravity's x, y flip)
    pr[:, 2, :] = -pr[:, 2, :]
    assert audit_imu_turns(base, RADIUS, replace(log, imu_pitch_roll_deg=pr)) == (2,)


def test_config_refuses_bad_drag_and_hysteresis() -> None:
    with pytest.raises(ValueError):
        SectionCalibration(hysteresis_deg=-1.0)
    with pytest.raises(ValueError):
        SectionCalibration(drag=0.9)


def test_shipped_config_model_uses_drag_and_hysteresis() -> None:
    """ArmModel.from_config carries the calibrated drag in its map and the hysteresis in its streaming tracker."""
    from pathlib import Path

    from aet_rt.config import load_config
    from aet_rt.kinematics.model import ArmModel

    root = Path(__file__).resolve().parents[2]
    model = ArmModel.from_config(load_config(root / "configs" / "vehicle.yaml"))
    cal = model.calibration
    drag = [s.drag for s in cal.sections]
    hyst = np.radians([s.hysteresis_deg for s in cal.sections])
    no_drag = tuple(s.model_copy(update={"drag": 0.0}) for s in cal.sections)
    plain = MotorMap.from_calibration(cal.model_copy(update={"sections": no_drag}), tuple(model.geometry.radii_m))
    D = np.array([0.0, 0.0, 0.0, 0.0, 10.0, 0.0])
    w = model.shape_from_motors(D).w
    assert drag[1] > 0.0 and np.all(hyst > 0.0)
    assert np.allclose(w[1], drag[1] * plain.shape_from_motors(D).w[2])
    tracker = model.shape_tracker()
    tracker.update(np.zeros(6), 0.0)
    out = tracker.update(np.array([-20.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.01).w  # a big step, then back to zero
    back = tracker.update(np.zeros(6), 0.01).w
    assert np.linalg.norm(out[0]) > 0.3
    assert np.linalg.norm(back[0]) == pytest.approx(hyst[0], abs=1e-9)  # section 1 stays bent by its play


def test_single_section_fit_generalises_to_the_multi_section_log() -> None:
    """Fitted on files 2, 3, 7 only (one section at a time), the shipped model beats the authors' solver on every
    disk of the multi-section file 1 it never saw."""
    from aet_rt.kinematics.calibration_run import fit_on, prepare, score

    base = authors_solver()
    logs = [load_log(authors_file(p)) for p in ("1-", "2-", "3-", "7-")]
    prepared = prepare(logs, base, RADIUS, audit=True)
    assert [p.turned for p in prepared] == [(), (2,), (2,), ()]
    res = fit_on(prepared[1:], base, RADIUS, "drag+hyst+delay", step=40, prior_weight=1.0)
    held = score(res.calibration, prepared[0], RADIUS)
    assert np.all(held.after.mean < held.authors_solver.mean)
    assert 0.05 < res.calibration.sections[1].drag < 0.2  # section 3 drags section 2 by roughly a tenth


def test_shipped_tracker_float_path_equals_the_batch_log_path() -> None:
    """The 500 Hz float path (update_m, metres) reproduces shape_from_log on a whole authors' log with the
    shipped drag, hysteresis and backlash; bad readings are refused."""
    from pathlib import Path

    from aet_rt.config import load_config
    from aet_rt.kinematics.model import ArmModel

    model = ArmModel.from_config(load_config(Path(__file__).resolve().parents[2] / "configs" / "vehicle.yaml"))
    log = load_log(authors_file("1-"))
    radii = tuple(model.geometry.radii_m)
    batch = shape_from_log(model.calibration, radii, log.D_mm, log.t_s, align=False).w.reshape(-1, 6)
    tracker = model.shape_tracker()
    dts = np.diff(log.t_s, prepend=log.t_s[0]).tolist()
    stream = np.array([tracker.update_m(d, dt) for d, dt in zip((log.D_mm * 1e-3).tolist(), dts, strict=True)])
    assert np.abs(stream - batch).max() <= 1e-12
    assert np.abs(stream - model.shape_from_motors(log.D_mm).w.reshape(-1, 6)).max() > np.radians(0.1)
    with pytest.raises(KinematicsInputError):
        tracker.update_m([0.0, 0.0, math.nan, 0.0, 0.0, 0.0], 0.002)
    with pytest.raises(KinematicsInputError):
        tracker.update_m([0.0] * 5, 0.002)
