"""The arm cascade against a reel plant with known answers: a reel that integrates speed, loaded elastically."""

from __future__ import annotations

import numpy as np

from aet_rt.control.arm_cascade import (
    CascadeGains,
    ConfigurationController,
    MotorLimits,
    SpeedLoop,
    TensionLoop,
)
from aet_rt.kinematics.shape import ArmConfiguration

K_LOAD = 2.0  # N·m of holding load per m of displacement (file 2's section-1 figure)


def _ideal_motors(shape: ArmConfiguration) -> np.ndarray:
    own = -0.024 * np.asarray(shape.w)
    return np.cumsum(own, axis=0).reshape(6)


def _run(d_desired: np.ndarray, seconds: float, gains: CascadeGains, ff: bool = True):
    tension = TensionLoop(gains, (lambda d: K_LOAD * d) if ff else None)
    speed = SpeedLoop(gains)
    d = np.zeros(6)
    torque_sp = np.zeros(6)
    history = []
    for k in range(int(seconds * 1000)):
        if k % 5 == 0:
            torque_sp = tension.update(d_desired, d, 0.005).torque_sp_nm
        if k % 2 == 0:
            v = speed.update(torque_sp, K_LOAD * d, np.zeros(6, bool), 0.002)
        d = d + v * 0.001
        history.append(d.copy())
    return d, np.array(history)


def test_step_converges_with_sub_millimetre_overshoot() -> None:
    target = np.array([0.01, -0.004, 0.012, 0.0, 0.02, 0.003])
    # With an exact holding-load model the length integral has nothing to do: test the P cascade alone.
    d, hist = _run(target, 4.0, CascadeGains(length_integral_per_s=0.0))
    assert np.allclose(d, target, atol=5e-5)  # well inside the 0.3 mm reel backlash
    overshoot = np.max(np.abs(hist) - np.abs(target), axis=0)
    # The acceleration limit, not the PI, sets the overshoot: v²/2a at the speed limit is 1 mm.
    assert np.all(overshoot < 0.5e-3)


def test_speed_and_acceleration_limits_hold() -> None:
    gains = CascadeGains()
    _, hist = _run(np.full(6, 0.05), 1.0, gains)
    v = np.diff(hist, axis=0) / 0.001
    assert np.max(np.abs(v)) <= gains.speed_limit_m_s + 1e-12
    a = np.diff(v[::2], axis=0) / 0.002
    assert np.max(np.abs(a)) <= gains.accel_limit_m_s2 * 1.0001


def test_torque_set_point_saturates_at_the_tension_limit() -> None:
    gains = CascadeGains()
    cmd = TensionLoop(gains).update(np.full(6, 0.05), np.zeros(6))
    assert np.all(cmd.torque_sp_nm == gains.tension_limit_nm) and cmd.saturated.all()
    cmd = TensionLoop(gains).update(np.full(6, -0.05), np.zeros(6))
    assert np.all(cmd.torque_sp_nm == -gains.tension_limit_nm)


def test_floor_keeps_a_loaded_pair_taut() -> None:
    gains = CascadeGains()
    loop = TensionLoop(gains, lambda d: K_LOAD * d)
    # Holding 20 mm (load 0.04 N·m) while the reel is 10 mm past the set-point: a plain P term would ask the
    # reel to push (negative drive), unloading the pulling tendon.
    cmd = loop.update(np.full(6, 0.02), np.full(6, 0.03))
    assert np.all(cmd.torque_sp_nm >= gains.tension_floor_nm) and cmd.floor_active.all()
    straight = loop.update(np.zeros(6), np.full(6, 0.001))
    assert not straight.floor_active.any()


def test_anti_windup_recovers_quickly_after_saturation() -> None:
    gains = CascadeGains()
    speed = SpeedLoop(gains)
    for _ in range(2000):  # 4 s pinned at the speed limit against a stuck reel
        speed.update(np.full(6, 0.09), np.zeros(6), np.zeros(6, bool), 0.002)
    steps = 0
    while speed.last_command[0] > 0 and steps < 1000:
        speed.update(np.zeros(6), np.full(6, 0.05), np.zeros(6, bool), 0.002)
        steps += 1
    # Without anti-windup the integral (≈ 0.36 N·m·s) would hold the command positive for seconds.
    assert steps * 0.002 < 0.25


def test_stale_reply_holds_then_decays() -> None:
    gains = CascadeGains()
    speed = SpeedLoop(gains)
    for _ in range(200):
        speed.update(np.full(6, 0.02), np.zeros(6), np.zeros(6, bool), 0.002)
    held = speed.last_command
    stale = np.array([True, False, False, False, False, False])
    out = speed.update(np.full(6, 0.02), np.full(6, np.nan), stale, 0.002)
    assert out[0] == held[0]
    for _ in range(gains.stale_hold_cycles + 60):
        out = speed.update(np.full(6, 0.02), np.zeros(6), stale, 0.002)
    assert out[0] == 0.0 and out[1] > 0.0


def test_configuration_controller_projects_onto_limits() -> None:
    limits = MotorLimits()
    ctrl = ConfigurationController(_ideal_motors, limits)
    too_far = ArmConfiguration.from_alpha_beta(np.array([2.5, 0.5, 0.2]), np.array([0.3, 1.0, -2.0]))
    d, limited = ctrl.update(too_far)
    assert limited
    ok, limited_ok = ctrl.update(
        ArmConfiguration.from_alpha_beta(np.array([0.5, 0.5, 0.2]), np.array([0.3, 1.0, -2.0])))
    assert not limited_ok and np.allclose(ok, _ideal_motors(ArmConfiguration.from_alpha_beta(
        np.array([0.5, 0.5, 0.2]), np.array([0.3, 1.0, -2.0]))))
    assert np.all(np.abs(d) <= limits.travel_m)


def test_length_integral_removes_the_droop_without_a_load_model() -> None:
    """No holding-load feed-forward: P alone droops by K_LOAD·D/K_l; the integral brings the reel home."""
    target = np.array([0.02, -0.01, 0.02, 0.0, 0.015, 0.005])
    droop_only, _ = _run(target, 6.0, CascadeGains(length_integral_per_s=0.0), ff=False)
    with_integral, hist = _run(target, 12.0, CascadeGains(), ff=False)
    assert np.max(np.abs(droop_only - target)) > 1e-3  # ≈ 2 mm at 20 mm: the experiment's observation
    assert np.allclose(with_integral, target, atol=1e-4)
    assert np.all(np.max(np.abs(hist) - np.abs(target), axis=0) < 1e-3)  # conditional integration: no wind-up


def test_travel_limit_shrinks_the_overrunning_section_and_keeps_the_distal_bend() -> None:
    """Sections 1 and 2 bent the same way: motor pair 2 needs 0.024·(1.2 + 1.5) = 64.8 mm > 60 mm of travel.

    The projection shrinks section 2 to the bend that fits (60/24 − 1.2 = 1.3 rad) and section 3 keeps its own
    +0.4 rad; plain per-motor clipping would have bent section 3 by only +0.2 rad (the 4.8 mm section 2 missed).
    """
    ctrl = ConfigurationController(_ideal_motors, MotorLimits(travel_m=0.06))
    w = np.zeros((3, 2))
    w[:, 0] = [-1.2, -1.5, 0.4]
    d, limited = ctrl.update(ArmConfiguration(w))
    assert limited
    assert np.allclose(d, [0.0288, 0.0, 0.06, 0.0, 0.0504, 0.0])
    achieved = -np.diff(np.concatenate([[0.0], d[0::2]])) / 0.024
    assert np.allclose(achieved, [-1.2, -1.3, 0.4])
    clipped = np.clip(_ideal_motors(ArmConfiguration(w)), -0.06, 0.06)  # the old per-motor clip, for contrast
    assert np.isclose(-(clipped[4] - clipped[2]) / 0.024, 0.2)


def test_travel_projection_keeps_direction_and_never_overruns() -> None:
    ctrl = ConfigurationController(_ideal_motors, MotorLimits(travel_m=0.05))
    rng = np.random.default_rng(3)
    for _ in range(50):
        shape = ArmConfiguration.from_alpha_beta(rng.uniform(0.0, 1.8, 3), rng.uniform(-np.pi, np.pi, 3))
        d, _limited = ctrl.update(shape)
        assert np.all(np.abs(d) <= 0.05 + 1e-12)
        projected, _ = ctrl.limit_travel(shape)
        w0, w1 = np.asarray(shape.w), np.asarray(projected.w)
        # each section only scaled: β kept
        assert np.allclose(w0[:, 0] * w1[:, 1] - w0[:, 1] * w1[:, 0], 0.0, atol=1e-12)
        assert np.all(np.einsum("ij,ij->i", w0, w1) >= -1e-15) and np.all(np.hypot(*w1.T) <= np.hypot(*w0.T) + 1e-12)


def test_speed_limit_slows_the_section_that_cannot_keep_up_and_keeps_the_distal_one() -> None:
    """Section 1 asked to jump 0.5 rad (12 mm on motor 1) at 10 mm/s, 100 Hz: D_d moves 0.1 mm per call.

    Section 1 ramps at exactly 0.1 mm per call (120 calls); section 2 (+0.2 rad, opposite: its motors travel
    12 − 4.8 = 7.2 mm) is slowed too; no motor step ever exceeds 0.1 mm and both arrive exactly.
    """
    ctrl = ConfigurationController(_ideal_motors, MotorLimits(travel_m=0.06, speed_m_s=0.01))
    ctrl.update(ArmConfiguration(np.zeros((3, 2))), 0.01)
    w = np.zeros((3, 2))
    w[:, 0] = [-0.5, 0.2, 0.0]
    last = np.zeros(6)
    for k in range(1, 131):
        d, limited = ctrl.update(ArmConfiguration(w), 0.01)
        assert np.all(np.abs(d - last) <= 1e-4 + 1e-15)
        achieved = -np.diff(np.concatenate([[0.0], d[0::2]])) / 0.024
        assert np.isclose(achieved[0], -min(0.5, k * 1e-4 / 0.024))
        if k < 120:
            assert limited
        last = d
    assert np.allclose(achieved, [-0.5, 0.2, 0.0]) and not limited
    # without dt the speed limit is off: the whole step at once
    ctrl.reset()
    d, _ = ctrl.update(ArmConfiguration(-w))
    assert np.allclose(d, _ideal_motors(ArmConfiguration(-w)))
