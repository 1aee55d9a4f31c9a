"""Rotation-vector splines and SE(3) trajectories: waypoints, unwrapping, angular rates vs finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aet_rt.kinematics.so3 import exp_so3
from aet_rt.planning.errors import PlanningInputError
from aet_rt.planning.rotation import (
    RotationSpline,
    Se3Trajectory,
    flat_attitude,
    right_jacobian,
    right_jacobian_rate,
    unwrap_rotation_vectors,
)


def _vee(M: np.ndarray) -> np.ndarray:
    return np.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], axis=-1)


def _spinning_rotations() -> np.ndarray:
    """A yaw sweep through 3.5 turns with some tilt: raw rotation vectors wrap several times."""
    yaw = np.linspace(0.0, 7.0 * np.pi, 9)
    return (Rotation.from_euler("z", yaw[:, None]) * Rotation.from_rotvec([0.3, -0.2, 0.0])).as_matrix()


def test_spline_passes_through_rotations_and_unwraps() -> None:
    Rs = _spinning_rotations()
    sp = RotationSpline.through(Rs, np.full(len(Rs) - 1, 0.8))
    R, w, _ = sp.sample(sp.phi.breaks)
    np.testing.assert_allclose(R, Rs, atol=1e-10)
    phi = sp.phi.evaluate(sp.phi.breaks)
    assert np.all(np.linalg.norm(np.diff(phi, axis=0), axis=1) < np.pi)
    np.testing.assert_allclose(w[[0, -1]], 0.0, atol=1e-12)  # at rest at both ends
    # the yaw keeps turning the same way: no reversal from a wrapped waypoint
    assert np.all(w[1:-1, 2] > 0.0)


def test_angular_velocity_and_acceleration_match_finite_differences() -> None:
    rng = np.random.default_rng(2)
    Rs = Rotation.from_rotvec(np.cumsum(rng.normal(scale=1.2, size=(6, 3)), axis=0)).as_matrix()
    sp = RotationSpline.through(Rs, rng.uniform(0.5, 1.5, 5), reference=Rotation.from_rotvec([0.1, 2.0, 0]).as_matrix())
    t = np.linspace(0.01, sp.total_duration - 0.01, 200)
    h = 1e-5
    R, w, wd = sp.sample(t)
    Rp, wp, _ = sp.sample(t + h)
    Rm, wm, _ = sp.sample(t - h)
    w_fd = _vee((Rp - Rm) / (2 * h) @ np.swapaxes(R, 1, 2))
    np.testing.assert_allclose(w, w_fd, atol=1e-7 * np.abs(w).max())
    np.testing.assert_allclose(wd, (wp - wm) / (2 * h), atol=1e-6 * np.abs(wd).max())


def test_right_jacobian_rate_including_the_series_branch() -> None:
    rng = np.random.default_rng(3)
    for scale in (1e-4, 1e-2, 0.5, 2.5):
        phi = rng.normal(size=(20, 3))
        phi *= scale / np.linalg.norm(phi, axis=1, keepdims=True)
        phid = rng.normal(size=(20, 3))
        h = 1e-6
        fd = (right_jacobian(phi + h * phid) - right_jacobian(phi - h * phid)) / (2 * h)
        np.testing.assert_allclose(right_jacobian_rate(phi, phid), fd, atol=1e-8)
        # J_r is the right Jacobian: Exp(φ + δ) ≈ Exp(φ)·Exp(J_r δ)
        d = 1e-7 * rng.normal(size=(20, 3))
        lhs = exp_so3(phi + d)
        rhs = exp_so3(phi) @ exp_so3(np.einsum("nij,nj->ni", right_jacobian(phi), d))
        np.testing.assert_allclose(lhs, rhs, atol=1e-13)


def test_unwrap_picks_the_nearest_equivalent_vector() -> None:
    out = unwrap_rotation_vectors([[0.0, 0.0, 3.0], [0.0, 0.0, -3.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(out, [[0, 0, 3.0], [0, 0, 2 * np.pi - 3.0], [0, 0, 2 * np.pi]], atol=1e-12)


def test_se3_trajectory_sample() -> None:
    poses = np.tile(np.eye(4), (4, 1, 1))
    poses[:, :3, 3] = [[0, 0, 1], [1, 0, 1], [1, 1, 1.5], [0, 1, 1]]
    poses[:, :3, :3] = Rotation.from_euler("z", [[0.0], [1.5], [3.0], [4.5]]).as_matrix()
    tr = Se3Trajectory.through(poses, [1.0, 1.2, 0.9])
    s = tr.sample(tr.position.breaks)
    np.testing.assert_allclose(s.pose, poses, atol=1e-10)
    t = np.linspace(0.1, 3.0, 7)
    h = 1e-6
    s, sp, sm = tr.sample(t), tr.sample(t + h), tr.sample(t - h)
    assert s.pose.shape == (7, 4, 4) and s.twist.shape == (7, 6) and s.accel.shape == (7, 6)
    np.testing.assert_allclose(s.twist[:, :3], (sp.pose[:, :3, 3] - sm.pose[:, :3, 3]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(s.accel, (sp.twist - sm.twist) / (2 * h), atol=1e-5)


def test_flat_attitude_aligns_thrust_with_acceleration_plus_gravity() -> None:
    a = np.array([[0.0, 0.0, 0.0], [2.0, -1.0, 0.5], [-3.0, 0.0, -2.0]])
    yaw = np.array([0.0, 0.7, -2.0])
    R = flat_attitude(a, yaw)
    f = a + np.array([0, 0, 9.80665])
    np.testing.assert_allclose(R[:, :, 2], f / np.linalg.norm(f, axis=1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    # the heading direction lies in the body x–z plane, ahead of the vehicle (the controller's convention)
    x_c = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(3)], axis=1)
    np.testing.assert_allclose(np.einsum("ni,ni->n", R[:, :, 1], x_c), 0.0, atol=1e-12)
    assert np.all(np.einsum("ni,ni->n", R[:, :, 0], x_c) > 0.0)
    with pytest.raises(PlanningInputError, match="thrust"):
        flat_attitude([0.0, 0.0, -10.0], 0.0)


def test_bad_rotations_are_refused() -> None:
    with pytest.raises(PlanningInputError, match="rotation"):
        RotationSpline.through(np.ones((3, 3, 3)), [1.0, 1.0])
