"""The arm's physics: shape follows the reels, loads match the authors' bench figure, big bends go slack."""

from __future__ import annotations

import numpy as np

from aet_rt.sim.arm_physics import KG_CM, ArmPhysics


def _settle(arm: ArmPhysics, d_m: np.ndarray, seconds: float = 3.0):
    out = None
    for _ in range(int(seconds * 500)):
        out = arm.step(0.002, d_m)
    assert out is not None
    return out


def test_shape_settles_to_the_ideal_map() -> None:
    arm = ArmPhysics()
    d = np.array([0.01, -0.005, 0.012, 0.0, 0.02, 0.004])
    out = _settle(arm, d)
    expected = arm.commanded_w(d)
    # Within the backlash play: each section's own displacement is a difference of two played readings.
    tol = max(arm.params.backlash_m) / min(arm.params.tendon_radius_m) + 1e-4
    assert np.allclose(out.shape.w, expected, atol=tol)
    assert np.allclose(arm.motors_from_w(out.shape.w), d, atol=4e-4)


def test_reel_load_matches_the_bench_log_scale() -> None:
    arm = ArmPhysics()
    out = _settle(arm, np.array([0.0467, 0.0, 0.0467, 0.0, 0.0467, 0.0]))
    # File 2: 46.7 mm of section-1 travel needed about −0.97 kg·cm at the reel.
    assert -1.1 < out.reel_torque_nm[0] / KG_CM < -0.85
    assert abs(out.reel_torque_nm[1]) < 0.01


def test_large_bends_lose_pretension_and_go_slack() -> None:
    arm = ArmPhysics()
    small = _settle(arm, np.array([0.01, 0, 0.01, 0, 0.01, 0]))
    assert not small.slack.any()
    arm.reset()
    rho = arm.params.tendon_radius_m[0]
    big = _settle(arm, np.array([rho * 2.3, 0, rho * 2.3, 0, rho * 2.3, 0]))
    assert big.slack[0].any()


def test_backlash_delays_reversal() -> None:
    arm = ArmPhysics()
    _settle(arm, np.array([0.01, 0, 0.01, 0, 0.01, 0]))
    w_before = arm.shape.w.copy()
    _settle(arm, np.array([0.0099, 0, 0.0099, 0, 0.0099, 0]), 1.0)  # reversal smaller than half the play
    assert np.allclose(arm.shape.w, w_before, atol=1e-6)
