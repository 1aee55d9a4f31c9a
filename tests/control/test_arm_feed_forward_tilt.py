"""The arm feed-forward's attitude offset keeps the final set-point within the position loop's tilt limit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aet_rt.config import load_config
from aet_rt.control.arm_feed_forward import ArmFeedForwardLoop, BoardAttitudeModel, limit_tilt, offset_attitude
from aet_rt.control.arm_response import SIM_ARM_RESPONSE
from aet_rt.control.uav import (
    ArmFeedForward,
    AttitudeCommand,
    HoverThrustEstimator,
    UavGains,
    UavPositionController,
    UavReference,
)
from aet_rt.kinematics.model import ArmModel

SIM = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"
MAX_TILT = 0.5


def _R(target: AttitudeCommand) -> np.ndarray:
    return Rotation.from_quat(target.quaternion_wxyz, scalar_first=True).as_matrix()


def _tilt(target: AttitudeCommand) -> float:
    return math.acos(float(np.clip(_R(target)[2, 2], -1.0, 1.0)))


def _yaw(target: AttitudeCommand) -> float:
    """The position loop's yaw: body y ⊥ (cos ψ, sin ψ, 0)."""
    y = _R(target)[:, 1]
    return math.atan2(-y[0], y[1])


def _target(rotation: Rotation, tilt_limited: bool = False) -> AttitudeCommand:
    return AttitudeCommand(rotation.as_quat(scalar_first=True), 0.55, np.array([0.1, 0.0, 0.0]), tilt_limited, False)


def _outward_body(target: AttitudeCommand) -> tuple[np.ndarray, np.ndarray]:
    """Body-axis unit rotations that tilt the target further out and sideways (both with no body-z part)."""
    R = _R(target)
    k = np.cross([0.0, 0.0, 1.0], R[:, 2])
    k /= np.linalg.norm(k)
    return R.T @ k, R.T @ np.cross(R[:, 2], k)


def test_pitch_at_the_limit_plus_more_pitch_is_the_target_at_the_limit() -> None:
    at_limit = _target(Rotation.from_euler("y", MAX_TILT), tilt_limited=True)
    out = limit_tilt(offset_attitude(at_limit, np.array([0.0, 0.05, 0.0])), MAX_TILT)
    assert np.allclose(out.quaternion_wxyz, at_limit.quaternion_wxyz, atol=1e-12)
    assert out.tilt_limited and out.thrust == at_limit.thrust and not out.thrust_limited


def test_an_offset_off_the_tilt_direction_is_clipped_onto_the_limit_with_yaw_kept() -> None:
    ctrl = UavPositionController(UavGains(max_tilt_rad=MAX_TILT), HoverThrustEstimator())
    sp = UavReference(np.array([10.0, 4.0, 0.0]), np.zeros(3), np.zeros(3), yaw_rad=0.7)
    at_limit = ctrl.update(np.zeros(3), np.zeros(3), np.eye(3), sp, 0.01)
    assert at_limit.tilt_limited and _tilt(at_limit) == pytest.approx(MAX_TILT, abs=1e-12)
    outward, sideways = _outward_body(at_limit)
    offset = offset_attitude(at_limit, 0.06 * outward + 0.04 * sideways)
    assert _tilt(offset) > MAX_TILT + 0.05  # the offset alone would break the limit
    out = limit_tilt(offset, MAX_TILT)
    z_offset, z_out = _R(offset)[:, 2], _R(out)[:, 2]
    azimuth = math.atan2(z_offset[1], z_offset[0])
    expected_z = [math.sin(MAX_TILT) * math.cos(azimuth), math.sin(MAX_TILT) * math.sin(azimuth), math.cos(MAX_TILT)]
    assert np.allclose(z_out, expected_z, atol=1e-12)
    assert _yaw(out) == pytest.approx(_yaw(offset), abs=1e-12)  # the offset attitude's yaw (position loop's sense)
    assert out.tilt_limited and out.thrust == at_limit.thrust
    assert np.array_equal(out.torque_ff_nm, at_limit.torque_ff_nm)


def test_below_the_limit_the_offset_passes_unchanged() -> None:
    below = _target(Rotation.from_euler("xyz", [0.1, -0.15, 1.2]))
    offset = offset_attitude(below, np.array([0.06, -0.04, 0.0]))
    assert _tilt(offset) < MAX_TILT
    out = limit_tilt(offset, MAX_TILT)
    assert out is offset and not out.tilt_limited
    assert not np.allclose(out.quaternion_wxyz, below.quaternion_wxyz)  # the offset is there


@pytest.mark.parametrize("yaw", [0.0, 2.5])
def test_loop_output_respects_the_tilt_limit(yaw: float) -> None:
    model = ArmModel.from_config(load_config(SIM))
    loop = ArmFeedForwardLoop(model, SIM_ARM_RESPONSE, BoardAttitudeModel((2.0, 2.0), (1.8, 1.8)))
    ff = ArmFeedForward(0.3, np.zeros(3), np.zeros(3))  # present: the offset comes from the target's torque
    ctrl = UavPositionController(UavGains(max_tilt_rad=MAX_TILT), HoverThrustEstimator())
    sp = UavReference(np.array([-10.0, 0.0, 0.0]), np.zeros(3), np.zeros(3), yaw_rad=yaw)
    target = ctrl.update(np.zeros(3), np.zeros(3), np.eye(3), sp, 0.01)
    settled = loop.apply(target, ff, 0.01, max_tilt_rad=MAX_TILT)  # starts settled at this torque: no offset
    assert _tilt(settled) == pytest.approx(MAX_TILT, abs=1e-9)
    outward, _ = _outward_body(target)
    torque = np.where(np.abs(outward[:2]) > 1e-9, np.sign(outward[:2]), 0.0)  # 0.5 rad asked: clipped to 5°
    stepped = AttitudeCommand(target.quaternion_wxyz, target.thrust, np.array([*torque, 0.0]), True, False)
    out = loop.apply(stepped, ff, 0.01, max_tilt_rad=MAX_TILT)
    unclipped = offset_attitude(stepped, np.radians([5.0, 5.0, 0.0]) * np.array([*torque, 0.0]))
    assert _tilt(unclipped) > MAX_TILT + 0.05
    assert _tilt(out) == pytest.approx(MAX_TILT, abs=1e-12) and out.tilt_limited
    assert _yaw(out) == pytest.approx(_yaw(unclipped), abs=1e-12)
    if yaw == 0.0:  # pure pitch out: clipped back onto the position loop's target
        assert np.allclose(out.quaternion_wxyz, target.quaternion_wxyz, atol=1e-12)
    else:  # the sideways share of the offset stays
        assert not np.allclose(out.quaternion_wxyz, target.quaternion_wxyz, atol=1e-3)
