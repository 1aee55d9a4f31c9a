from __future__ import annotations

import numpy as np

from aet_rt.kinematics.so3 import angle_between, exp_so3, gravity_in_disk, rot_x, rot_y, rot_z, zyx_pitch_roll


def test_exp_is_rotation_and_series_continuous() -> None:
    rng = np.random.default_rng(1)
    v = rng.normal(size=(200, 3)) * rng.uniform(0, 3, size=(200, 1))
    R = exp_so3(v)
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    a, b = exp_so3(np.array([0.0, 0.0, 0.999e-3])), exp_so3(np.array([0.0, 0.0, 1.001e-3]))
    assert np.allclose(a, b, atol=1e-5)
    assert np.allclose(exp_so3(np.array([0.3, 0.0, 0.0])), rot_x(0.3))


def test_zyx_roundtrip_and_gravity() -> None:
    R = rot_z(0.4) @ rot_y(-0.7) @ rot_x(1.1)
    p, r = zyx_pitch_roll(R)
    assert np.isclose(p, -0.7) and np.isclose(r, 1.1)
    u = gravity_in_disk(p, r)
    assert np.allclose(u, R.T @ np.array([0.0, 0.0, 1.0]))
    assert np.isclose(angle_between(u, u), 0.0)


def test_arm_shape_alpha_beta_roundtrip() -> None:
    from aet_rt.kinematics.shape import ArmConfiguration

    alpha = np.array([0.3, 1.2, 2.0])
    beta = np.array([0.1, -2.5, 3.0])
    s = ArmConfiguration.from_alpha_beta(alpha, beta)
    assert np.allclose(s.alpha, alpha) and np.allclose(s.beta, beta)
    assert s.q.shape == (6,)
    assert not s.w.flags.writeable
