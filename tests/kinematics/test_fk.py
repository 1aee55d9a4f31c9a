"""FK and Jacobian against the facts of KINEMATICS.md §2, §6 (independent formulas, central differences)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aet_rt.kinematics import fk, tip_kinematics
from aet_rt.kinematics.mat3 import log_rotation
from aet_rt.kinematics.so3 import angle_between, gravity_in_disk, rot_y, rot_z
from tests.external import require_authors

L = np.array([0.21, 0.21, 0.21])
AMAX = np.radians([105.0, 120.0, 132.0])


def _random_w(rng: np.random.Generator, n: int) -> np.ndarray:
    alpha = rng.uniform(0, 1, size=(n, 3)) * AMAX
    beta = rng.uniform(-np.pi, np.pi, size=(n, 3))
    return np.stack([-alpha * np.cos(beta), alpha * np.sin(beta)], axis=-1)


def _eq6(alpha: float, beta: float, length: float) -> np.ndarray:
    """The paper's eq. (6): Rodrigues about k = (−cos β, sin β, 0); tip towards d(β) = (sin β, cos β, 0)."""
    k = np.array([-np.cos(beta), np.sin(beta), 0.0])
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R = np.eye(3) + np.sin(alpha) * K + (1 - np.cos(alpha)) * K @ K
    d = np.array([np.sin(beta), np.cos(beta), 0.0])
    p = length / alpha * ((1 - np.cos(alpha)) * d + np.sin(alpha) * np.array([0.0, 0.0, 1.0]))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def test_section_transform_equals_eq6_and_webster_jones() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        alpha, beta = rng.uniform(0.01, 2.3), rng.uniform(-np.pi, np.pi)
        w = np.array([[-alpha * np.cos(beta), alpha * np.sin(beta)]] * 3)
        T = fk.section_transforms(w, L)[0]
        assert np.allclose(T, _eq6(alpha, beta, 0.21), atol=1e-14)
        phi = np.pi / 2 - beta
        R_wj = rot_z(phi) @ rot_y(alpha) @ rot_z(-phi)
        p_wj = rot_z(phi) @ (0.21 / alpha * np.array([1 - np.cos(alpha), 0.0, np.sin(alpha)]))
        assert np.allclose(T[:3, :3], R_wj, atol=1e-14)
        assert np.allclose(T[:3, 3], p_wj, atol=1e-14)


def test_rotations_are_proper_and_series_branch_continuous() -> None:
    rng = np.random.default_rng(1)
    T = fk.disk_poses(_random_w(rng, 500), L)
    R = T[..., :3, :3]
    assert np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max() < 1e-13
    assert np.abs(np.linalg.det(R) - 1).max() < 1e-13
    # Just below the series switch the series branch agrees with the closed form (eq. 6).
    for alpha in (0.999e-3, 3e-4):
        beta = 0.7
        w = np.array([[-alpha * np.cos(beta), alpha * np.sin(beta)]] * 3)
        assert np.abs(fk.section_transforms(w, L)[0] - _eq6(alpha, beta, 0.21)).max() < 1e-10
    assert np.all(np.isfinite(fk.section_transforms(np.zeros((3, 2)), L)))


def test_straight_arm_and_bend_direction() -> None:
    T = fk.tip_pose(np.zeros((3, 2)), L, np.zeros(3))
    assert np.allclose(T, np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.63], [0, 0, 0, 1]]), atol=1e-15)
    # β = 0 bends towards +y, β = 90° towards +x (KINEMATICS.md §2).
    for beta, axis in ((0.0, 1), (np.pi / 2, 0)):
        w = np.array([[-0.5 * np.cos(beta), 0.5 * np.sin(beta)], [0, 0], [0, 0]])
        assert fk.tip_pose(w, L, np.zeros(3))[axis, 3] > 0.05


def _numeric_jacobian(w: np.ndarray, tool: np.ndarray, h: float = 1e-6) -> np.ndarray:
    q = w.reshape(6)
    J = np.zeros((6, 6))
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        Tp, Tm = fk.tip_pose((q + dq).reshape(3, 2), L, tool), fk.tip_pose((q - dq).reshape(3, 2), L, tool)
        J[:3, k] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        J[3:, k] = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * h)
    return J


@pytest.mark.parametrize("tool", [np.zeros(3), np.array([0.01, -0.02, 0.05])])
def test_jacobian_matches_central_differences(tool: np.ndarray) -> None:
    rng = np.random.default_rng(2)
    shapes = list(_random_w(rng, 20))
    shapes.append(np.array([[1e-5, -2e-5], [0.3, 0.1], [0.0, 0.0]]))  # series branch in play
    shapes.append(np.zeros((3, 2)))
    for w in shapes:
        J_num = _numeric_jacobian(w, tool)
        assert np.abs(fk.jacobian(w, L, tool) - J_num).max() < 1e-7
        _, _, cols = tip_kinematics.fk_jacobian(list(w.reshape(6)), (0.21, 0.21, 0.21), tuple(tool))
        assert np.abs(np.array(cols).T - J_num).max() < 1e-7
    batch = _random_w(rng, 7)
    assert np.allclose(fk.jacobian(batch, L, tool)[3], fk.jacobian(batch[3], L, tool), atol=1e-15)


def test_straight_arm_jacobian_has_rank_four() -> None:
    s = np.linalg.svd(fk.jacobian(np.zeros((3, 2)), L, np.zeros(3)), compute_uv=False)
    assert np.sum(s > 1e-9) == 4


def test_fast_fk_equals_vectorised() -> None:
    rng = np.random.default_rng(3)
    tool = np.array([0.0, 0.01, 0.03])
    for w in _random_w(rng, 50):
        T = fk.tip_pose(w, L, tool)
        p, R = tip_kinematics.fk(list(w.reshape(6)), (0.21, 0.21, 0.21), (0.0, 0.01, 0.03))
        assert np.allclose(p, T[:3, 3], atol=1e-15) and np.allclose(np.reshape(R, (3, 3)), T[:3, :3], atol=1e-15)


def test_log_rotation_matches_scipy_including_near_pi() -> None:
    rng = np.random.default_rng(4)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 200), np.pi - rng.uniform(0, 1e-3, 50), rng.uniform(0, 1e-6, 50)])
    for v in axes * angles[:, None]:
        R = Rotation.from_rotvec(v).as_matrix()
        got = np.array(log_rotation(tuple(R.reshape(9))))  # type: ignore[arg-type]
        assert np.allclose(Rotation.from_rotvec(got).as_matrix(), R, atol=1e-9)


def test_fk_reproduces_the_authors_logged_disk_attitudes() -> None:
    """File 7 logs the authors' (α, β) and their modelled end-disk attitudes: our chain must give the same tilt.

    Their est columns are in another Euler branch (data/authors/README.md): est_roll is the pitch and
    est_pitch − 180° the roll; compared by the gravity direction in the IMU frame, R_I^IMU = R_y(π) R_B^S R_y(π).
    Their β is ours + 180° (a pure relabelling of the base rotation, KINEMATICS.md §1).
    """
    path = require_authors("7-Figure5a-arm_single_config_evaluation.csv")
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))

    def col(key: str) -> np.ndarray:
        return np.array([float(r[key]) for r in rows])

    alpha = np.radians(np.stack([col(f"sec{i}_alpha (degree)") for i in (1, 2, 3)], axis=1))
    beta = np.radians(np.stack([col(f"sec{i}_beta (degree)") for i in (1, 2, 3)], axis=1)) - np.pi
    assert alpha.max() > np.radians(85)  # the file swings each section far
    w = np.stack([-alpha * np.cos(beta), alpha * np.sin(beta)], axis=-1)
    R = fk.disk_poses(w, L)[..., :3, :3]
    R_imu = rot_y(np.pi) @ R @ rot_y(np.pi)
    for i in (1, 2, 3):
        pitch = np.radians(col(f"end{i}_est_roll (degree)"))
        roll = np.radians(col(f"end{i}_est_pitch (degree)")) - np.pi
        err = np.degrees(angle_between(R_imu[:, i - 1, 2, :], gravity_in_disk(pitch, roll)))
        assert err.max() < 0.01, i  # the log's own rounding
