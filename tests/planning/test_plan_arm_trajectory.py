"""Motor-space arm trajectories: speed limits via the 15/8 peak, section swings, limit checks."""

from __future__ import annotations

import numpy as np
import pytest

from aet_rt.config import load_config
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.planning.arm_trajectory import move_duration, plan_motor_moves, plan_shape_moves, section_swing
from aet_rt.planning.errors import PlanningInputError


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return ArmModel.from_config(load_config("configs/vehicle.yaml"))


def test_duration_puts_the_worst_motor_at_the_margin() -> None:
    delta = np.array([1.0, -12.0, 3.0, 0.0, 5.0, -2.0])
    T = move_duration(delta, speed_limit_mm_s=10.0, margin=0.8)
    tr = plan_motor_moves(np.vstack([np.zeros(6), delta]), 10.0, margin=0.8)
    assert tr.duration == pytest.approx(T)
    t = np.linspace(0.0, T, 100001)
    _, Dd, _ = tr.sample(t)
    peak = np.abs(Dd).max(axis=0)
    assert peak.max() == pytest.approx(8.0, rel=1e-8)  # 15/8·12/T = 0.8·10
    np.testing.assert_allclose(peak, tr.peak_speed_mm_s[0], rtol=1e-8)
    assert move_duration(np.full(6, 1e-4), 10.0) == 0.2  # short moves: the minimum duration


def test_waypoints_dwell_and_rest() -> None:
    W = np.array([np.zeros(6), [5, -5, 10, 0, 10, 0], [0, 0, -8, 8, -8, 8.0]])
    tr = plan_motor_moves(W, 10.0, dwell_s=1.0, travel_limit_mm=60.0)
    assert tr.trajectory.pieces == 3
    b = tr.trajectory.breaks
    D, Dd, Ddd = tr.sample(b)
    np.testing.assert_allclose(D, [W[0], W[1], W[1], W[2]], atol=1e-10)
    np.testing.assert_allclose(Dd, 0.0, atol=1e-10)
    np.testing.assert_allclose(Ddd, 0.0, atol=1e-9)
    with pytest.raises(PlanningInputError, match="travel"):
        plan_motor_moves(W * 10, 10.0, travel_limit_mm=60.0)


@pytest.mark.parametrize("section", [0, 1, 2])
def test_section_swing_moves_one_section_within_limits(model: ArmModel, section: int) -> None:
    amp = 0.8 * float(model.geometry.alpha_max_rad[section])
    base = ArmConfiguration(np.array([[0.1, 0.0], [0.0, 0.1], [-0.1, 0.0]]))
    tr = section_swing(model, section, amp, beta_rad=0.5, cycles=2, base=base)
    t = np.linspace(0.0, tr.duration, 4001)
    shapes = tr.shapes(model, t)
    others = [i for i in range(3) if i != section]
    np.testing.assert_allclose(shapes.w[:, others], np.broadcast_to(base.w[others], (len(t), 2, 2)), atol=1e-9)
    alpha = shapes.alpha[:, section]
    assert alpha.max() == pytest.approx(amp, rel=1e-6)
    # between the first and the last stroke end the section swings through straight in the plane β
    b = tr.trajectory.breaks
    inner = (t >= b[1]) & (t <= b[-2])
    w = shapes.w[inner, section]
    np.testing.assert_allclose(w[:, 0] * np.sin(0.5) + w[:, 1] * np.cos(0.5), 0.0, atol=1e-9)
    signed = w @ np.array([-np.cos(0.5), np.sin(0.5)])
    assert signed.max() == pytest.approx(amp, rel=1e-9) and signed.min() == pytest.approx(-amp, rel=1e-9)
    _, Dd, _ = tr.sample(t)
    assert np.abs(Dd).max() <= 0.9 * model.geometry.speed_limit_m_s * 1000.0 + 1e-9
    assert np.all(model.check_limits(ArmConfiguration(shapes.w[np.argmax(alpha)])).travel_ok)
    np.testing.assert_allclose(shapes.w[[0, -1]], np.broadcast_to(base.w, (2, 3, 2)), atol=1e-9)


def test_out_of_limit_shapes_are_refused(model: ArmModel) -> None:
    bad = ArmConfiguration.from_alpha_beta(np.array([0.0, 2.5, 0.0]), np.zeros(3))
    with pytest.raises(PlanningInputError, match="shape 1: section 2 bending"):
        plan_shape_moves(model, [ArmConfiguration(np.zeros((3, 2))), bad])
    with pytest.raises(PlanningInputError, match="amplitude"):
        section_swing(model, 0, 3.0)
    with pytest.raises(PlanningInputError, match="section"):
        section_swing(model, 3, 0.5)


def test_one_sided_swing_like_the_authors_flight_log(model: ArmModel) -> None:
    """File 14 ramps section 1 between 0 and 80° and back; a one-sided swing does the same within the speed limit."""
    amp = np.radians(80.21)  # the log's largest desired α of section 1
    tr = section_swing(model, 0, amp, cycles=2, one_sided=True, dwell_s=1.0)
    t = np.linspace(0.0, tr.duration, 6001)
    alpha = tr.shapes(model, t).alpha[:, 0]
    assert alpha.min() == pytest.approx(0.0, abs=1e-12) and alpha.max() == pytest.approx(amp, rel=1e-9)
    assert tr.waypoints_mm.shape[0] == 8  # 0, +A, dwell, 0, dwell, +A, dwell, 0
    np.testing.assert_allclose(tr.waypoints_mm[-1], tr.waypoints_mm[0], atol=1e-12)
    # the log's desired ramps run at ~16°/s; the speed-limited quintic averages the same order of magnitude
    rate = np.degrees(np.abs(np.gradient(alpha, t)))
    assert 10.0 < rate.max() < 40.0
