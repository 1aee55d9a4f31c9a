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
from aet_rt.kinematics.shape import ArmShape

K_LOAD = 2.0  # N·m of holding load per m of displacement (file 2's section-1 figure)


def _ideal_motors(shape: ArmShape) -> np.ndarray:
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
    too_far = ArmShape.from_alpha_beta(np.array([2.5, 0.5, 0.2]), np.array([0.3, 1.0, -2.0]))
    d, limited = ctrl.update(too_far)
    assert limited
    ok, limited_ok = ctrl.update(ArmShape.from_alpha_beta(np.array([0.5, 0.5, 0.2]), np.array([0.3, 1.0, -2.0])))
    assert not limited_ok and np.allclose(ok, _ideal_motors(ArmShape.from_alpha_beta(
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
