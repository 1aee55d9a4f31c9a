"""aet_rt.kinematics.mat3 against numpy (products) and scipy's Rotation (exp, log), incl. both sides of the
small-angle cut-off."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from aet_rt.kinematics import so3
from aet_rt.kinematics.mat3 import (
    IDENTITY,
    SERIES_BELOW,
    Mat3,
    as_mat3,
    exp_rotation,
    hat,
    log_rotation,
    mat_mul,
    mat_vec,
    rotation_z,
    transpose,
)

EPS = np.finfo(np.float64).eps
FloatArray = NDArray[np.float64]


def _arr(M: Mat3) -> FloatArray:
    return np.array(M).reshape(3, 3)


def _random_rotvecs(rng: np.random.Generator, n: int, angle: float) -> FloatArray:
    axes = rng.normal(size=(n, 3))
    out: FloatArray = axes / np.linalg.norm(axes, axis=1, keepdims=True) * angle
    return out


def test_products_and_transpose_agree_with_numpy() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        P, Q = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        x = rng.normal(size=3)
        Pm, Qm = as_mat3(P.ravel().tolist()), as_mat3(Q.ravel().tolist())
        # three products and two sums: within a few rounding errors of the magnitudes summed
        assert np.all(np.abs(_arr(mat_mul(Pm, Qm)) - P @ Q) <= 4 * EPS * (np.abs(P) @ np.abs(Q)))
        assert np.all(np.abs(np.array(mat_vec(Pm, *x.tolist())) - P @ x) <= 4 * EPS * (np.abs(P) @ np.abs(x)))
        assert _arr(transpose(Pm)).tolist() == P.T.tolist()


def test_hat_is_the_cross_product_matrix() -> None:
    rng = np.random.default_rng(2)
    for _ in range(50):
        v, u = rng.normal(size=3), rng.normal(size=3)
        K = _arr(hat(*v.tolist()))
        assert K.tolist() == so3.skew(v).tolist()
        np.testing.assert_allclose(K @ u, np.cross(v, u), rtol=0, atol=8 * EPS * np.abs(v).max() * np.abs(u).max())


def test_identity_and_rotation_z() -> None:
    assert _arr(IDENTITY).tolist() == np.eye(3).tolist()
    for angle in (0.0, 0.3, -2.0, math.pi):
        np.testing.assert_allclose(_arr(rotation_z(angle)), Rotation.from_euler("z", angle).as_matrix(),
                                   rtol=0, atol=4 * EPS)  # fmt: skip


@pytest.mark.parametrize(
    "angle",
    [0.0, 1e-12, 1e-8, 1e-6, SERIES_BELOW * (1 - 1e-9), SERIES_BELOW, SERIES_BELOW * (1 + 1e-9), 2e-3, 0.1, 1.0,
     3.0, math.pi - 1e-6],
)  # fmt: skip
def test_exp_agrees_with_scipy_on_both_sides_of_the_cut_off(angle: float) -> None:
    rng = np.random.default_rng(3)
    tol = 4 * EPS if angle < 0.1 else 8 * EPS  # B·(y² + z²) of a large angle: sums of terms up to ~2
    for v in _random_rotvecs(rng, 50, angle):
        R = _arr(exp_rotation(*v.tolist()))
        np.testing.assert_allclose(R, Rotation.from_rotvec(v).as_matrix(), rtol=0, atol=tol)
        np.testing.assert_allclose(R @ R.T, np.eye(3), rtol=0, atol=4 * EPS)
        np.testing.assert_allclose(R, so3.exp_so3(v), rtol=0, atol=tol)  # the array form, same rule


def test_exp_is_continuous_across_the_cut_off() -> None:
    """The series just below SERIES_BELOW and the closed form just above meet to within rounding."""
    rng = np.random.default_rng(4)
    for axis in _random_rotvecs(rng, 50, 1.0):
        below = _arr(exp_rotation(*(axis * math.nextafter(SERIES_BELOW, 0.0)).tolist()))
        above = _arr(exp_rotation(*(axis * SERIES_BELOW).tolist()))
        np.testing.assert_allclose(below, above, rtol=0, atol=2 * EPS)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-6, 1e-3, 0.5, 2.0, math.pi - 1e-3, math.pi - 1e-5, math.pi])
def test_log_agrees_with_scipy(angle: float) -> None:
    rng = np.random.default_rng(5)
    # the axis comes from the antisymmetric part, of size sin θ: its rounding grows as 1/sin θ towards π, where
    # the symmetric part takes over (its square root halves the digits)
    tol = 1e-7 if angle > math.pi - 1e-4 else 8 * EPS / max(math.sin(angle), 1e-3)
    for v in _random_rotvecs(rng, 30, angle):
        M = Rotation.from_rotvec(v).as_matrix()
        got = np.array(log_rotation(as_mat3(M.ravel().tolist())))
        want = Rotation.from_matrix(M).as_rotvec()
        if angle > math.pi - 1e-4 and np.dot(got, want) < 0.0:
            want = -want  # at π both signs name the same rotation
        np.testing.assert_allclose(got, want, rtol=0, atol=tol)
