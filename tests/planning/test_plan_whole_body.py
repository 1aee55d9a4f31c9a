"""Whole-body IK with the flatness-predicted attitude; predicted arm COM motion for the feed-forward."""

from __future__ import annotations

import numpy as np
import pytest

from aet_rt.config import load_config
from aet_rt.control.uav import ArmFeedForward, UavReference
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.planning.arm_trajectory import section_swing
from aet_rt.planning.errors import PlanningInputError
from aet_rt.planning.rotation import flat_attitude
from aet_rt.planning.whole_body import WholeBodyIk, WholeBodyReason, predicted_arm_motion


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return ArmModel.from_config(load_config("configs/vehicle.yaml"))


@pytest.fixture(scope="module")
def wb(model: ArmModel) -> WholeBodyIk:
    return WholeBodyIk(model)


PLAN = UavReference(np.array([1.0, -0.5, 2.0]), np.array([0.5, 0.0, 0.0]), np.array([1.0, 0.3, 0.0]), 0.3)
TRUE_SHAPE = ArmConfiguration.from_alpha_beta(np.array([0.5, 0.4, 0.3]), np.array([0.3, 1.0, 2.0]))


def _pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    dR = T_a[:3, :3].T @ T_b[:3, :3]
    angle = float(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))))
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) * 1000.0), angle


def test_reachable_target_is_solved_by_the_arm_alone(wb: WholeBodyIk) -> None:
    R = flat_attitude(PLAN.acceleration_m_s2, PLAN.yaw_rad)
    target = wb.tool_pose(PLAN.position_m, R, TRUE_SHAPE)
    res = wb.solve(target, PLAN)
    assert res.success and res.reason is WholeBodyReason.ARM_ONLY
    assert res.uav_offset_m == 0.0
    np.testing.assert_allclose(res.uav_attitude, R)
    p_err, r_err = _pose_error(wb.tool_pose(res.uav_position, res.uav_attitude, res.shape), target)
    assert p_err < 0.1 and r_err < 0.06
    assert res.position_error_mm == pytest.approx(p_err, abs=1e-9)


def test_predicted_attitude_enters_the_solution(wb: WholeBodyIk) -> None:
    """The plan accelerates at 1 m/s² (≈ 6° tilt): a level-attitude solution misses the tool by centimetres."""
    R = flat_attitude(PLAN.acceleration_m_s2, PLAN.yaw_rad)
    straightish = ArmConfiguration.from_alpha_beta(np.array([0.05, 0.05, 0.05]), np.zeros(3))
    target = wb.tool_pose(PLAN.position_m, R, straightish)
    res = wb.solve(target, PLAN, previous=straightish)
    assert res.success
    level = UavReference(PLAN.position_m, PLAN.velocity_m_s, np.zeros(3), PLAN.yaw_rad)
    naive = wb.solve(target, level, previous=straightish)
    tilted_truth = wb.tool_pose(PLAN.position_m, R, naive.shape)
    assert _pose_error(tilted_truth, target)[0] > 30.0  # what a level-attitude plan would really do


def test_out_of_reach_target_moves_the_uav(wb: WholeBodyIk, model: ArmModel) -> None:
    R = flat_attitude(PLAN.acceleration_m_s2, PLAN.yaw_rad)
    target = wb.tool_pose(PLAN.position_m, R, TRUE_SHAPE)
    shift = np.array([0.5, 0.2, 0.1])
    target[:3, 3] += shift
    res = wb.solve(target, PLAN, previous=TRUE_SHAPE)
    assert res.success and res.reason is WholeBodyReason.UAV_MOVED
    assert 0.0 < res.uav_offset_m < np.linalg.norm(shift)  # the arm takes part of the shift
    assert float(np.dot(res.uav_position - PLAN.position_m, shift)) > 0.0
    assert res.position_error_mm < 0.1 and res.rotation_error_deg < 0.06
    assert res.bending_ratio_max <= 1.0
    p_err, _ = _pose_error(wb.tool_pose(res.uav_position, res.uav_attitude, res.shape), target)
    assert p_err < 0.1


@pytest.mark.parametrize("mode", ["6d", "5d"])
def test_target_near_the_bending_limit_moves_the_uav_for_margin(wb: WholeBodyIk, model: ArmModel, mode: str) -> None:
    amax = model.geometry.alpha_max_rad
    near_limit = ArmConfiguration.from_alpha_beta(amax * np.array([0.92, 0.3, 0.2]), np.array([0.3, 0.3 + np.pi, 0.3]))
    assert np.all(model.check_limits(near_limit).travel_ok)
    R = flat_attitude(PLAN.acceleration_m_s2, PLAN.yaw_rad)
    target = wb.tool_pose(PLAN.position_m, R, near_limit)
    res = wb.solve(target, PLAN, previous=near_limit, mode=mode)
    assert res.success and res.reason is WholeBodyReason.UAV_MOVED
    assert res.bending_ratio_max < wb.params.dexterity_ratio and res.travel_ratio_max < 1.0
    assert 0.0 < res.uav_offset_m < 0.3
    assert res.position_error_mm < 0.1


def test_a_target_beyond_the_motor_travel_is_refused(wb: WholeBodyIk, model: ArmModel) -> None:
    """With the tool attitude and the UAV attitude fixed, R_B^E is fixed, and the distal motors' cumulative travel
    (≈ r·|Σ w_i|) follows it closely: moving the UAV cannot relieve it. No solution, and said so."""
    amax = model.geometry.alpha_max_rad
    # ≥ 15 mm past travel
    too_far = ArmConfiguration.from_alpha_beta(amax * np.array([0.95, 0.9, 0.5]), np.full(3, 0.3))
    assert not np.all(model.check_limits(too_far).travel_ok)
    R = flat_attitude(PLAN.acceleration_m_s2, PLAN.yaw_rad)
    res = wb.solve(wb.tool_pose(PLAN.position_m, R, too_far), PLAN, previous=too_far)
    assert not res.success and res.reason is WholeBodyReason.NO_SOLUTION


def test_unreachable_target_fails_clearly(wb: WholeBodyIk) -> None:
    target = np.eye(4)
    target[:3, 3] = PLAN.position_m + np.array([5.0, 0.0, 0.0])
    res = wb.solve(target, PLAN)
    assert not res.success and res.reason is WholeBodyReason.NO_SOLUTION
    assert np.abs(res.uav_position - PLAN.position_m).max() <= wb.params.max_uav_offset_m + 1e-12
    assert res.position_error_mm > 3000.0


@pytest.mark.parametrize("mode", ["6d", "5d"])
def test_tracking_a_moving_target_stays_on_one_branch(wb: WholeBodyIk, mode: str) -> None:
    """1.1 mm target steps: the joint steps stay small and vary smoothly (no jump to another IK branch)."""
    R = flat_attitude(PLAN.acceleration_m_s2, PLAN.yaw_rad)
    base = wb.tool_pose(PLAN.position_m, R, TRUE_SHAPE)
    prev = TRUE_SHAPE
    jumps = []
    for k in range(1, 16):
        target = base.copy()
        target[:3, 3] += [0.001 * k, -0.0005 * k, 0.0]
        res = wb.solve(target, PLAN, previous=prev, mode=mode)
        assert res.success and res.position_error_mm < 0.1
        jumps.append(float(np.abs(res.shape.q - prev.q).max()))
        prev = res.shape
    assert max(jumps) < 0.05
    assert np.abs(np.diff(jumps)).max() < 0.01


def test_bad_target_is_refused(wb: WholeBodyIk) -> None:
    with pytest.raises(PlanningInputError, match="target"):
        wb.solve(np.eye(3), PLAN)
    with pytest.raises(PlanningInputError, match="mode"):
        wb.solve(np.eye(4), PLAN, mode="3d")
    with pytest.raises(PlanningInputError, match="thrust"):
        wb.solve(np.eye(4), UavReference(np.zeros(3), np.zeros(3), np.array([0.0, 0.0, -12.0])))


def test_predicted_arm_motion_matches_a_fine_difference(model: ArmModel) -> None:
    tr = section_swing(model, 1, 1.2, beta_rad=0.4, cycles=1, dwell_s=0.5)
    t = np.arange(0.0, tr.duration, 0.01)  # the 100 Hz plan
    tilt = flat_attitude([1.0, 0.0, 0.0], 0.0)
    motion = predicted_arm_motion(model, t, tr.shapes(model, t).w, tilt)
    h = 1e-4
    probe = np.array([1.3, 4.1, 7.7])
    idx = np.searchsorted(t, probe)
    c = [model.com(tr.shapes(model, t[idx] + d).w) @ model.T_VB[:3, :3].T for d in (-h, 0.0, h)]
    fine = (c[0] - 2 * c[1] + c[2]) / h**2
    expected = fine @ tilt.T
    np.testing.assert_allclose(motion.com_accel_world_m_s2[idx], expected, atol=2e-3 * np.abs(expected).max())
    # while the arm dwells its COM does not accelerate and the moment is the static one
    still = int(np.searchsorted(t, tr.trajectory.breaks[1] + 0.25))  # inside the first dwell
    np.testing.assert_allclose(motion.com_accel_world_m_s2[still], 0.0, atol=1e-9)
    shape = tr.shapes(model, t[still : still + 1]).w[0]
    np.testing.assert_allclose(motion.com_moment_body_nm[still], tilt.T @ model.com_moment(shape, tilt), atol=1e-12)
    ff = motion.feed_forward(still)
    assert isinstance(ff, ArmFeedForward) and ff.mass_kg == pytest.approx(model.mass_kg)


def test_predicted_arm_motion_refuses_bad_input(model: ArmModel) -> None:
    with pytest.raises(PlanningInputError, match="times"):
        predicted_arm_motion(model, [0.0, 0.0, 1.0], np.zeros((3, 3, 2)))
    with pytest.raises(PlanningInputError, match="shapes"):
        predicted_arm_motion(model, [0.0, 0.5, 1.0], np.zeros((2, 3, 2)))


def test_holding_a_world_point_while_flying_a_circle(wb: WholeBodyIk, model: ArmModel) -> None:
    """The UAV flies a 0.3 m circle (tilting with its centripetal acceleration); the tool holds a fixed point
    below the centre, pointing down. Every 100 Hz solve succeeds and the arm moves smoothly."""
    from aet_rt.planning.shapes import PathOptions, circle

    path = circle(0.3, 6.0, PathOptions(altitude_m=2.0, ramp_s=1.0, laps=1, yaw_rad=0.2))
    t = np.arange(0.0, 3.0, 0.01)
    plans = [path.sample(t).setpoint(i) for i in range(len(t))]
    target = np.eye(4)
    target[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool axis straight down
    target[:3, 3] = [0.0, 0.0, 2.0 - 0.14 - 0.5]
    results = wb.track(np.broadcast_to(target, (len(t), 4, 4)), plans, mode="5d")
    assert all(r.success for r in results)
    assert max(r.position_error_mm for r in results) < 0.1
    q = np.array([r.shape.q for r in results])
    assert np.abs(np.diff(q, axis=0)).max() < 0.05
    tilt = np.degrees(np.arccos(np.array([r.uav_attitude[2, 2] for r in results])))
    assert tilt.max() > 1.0  # the predicted attitude really varied along the circle
