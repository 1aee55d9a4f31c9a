"""The airframe model and the emulated flight board's loops against answers known from physics."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from aet_rt.kinematics.so3 import rot_x
from aet_rt.sim.flight_board.control import (
    AttitudeController,
    FlightGains,
    Mixer,
    PositionController,
    RateController,
    attitude_from_thrust_axis,
)
from aet_rt.sim.quadrotor import GRAVITY, ArmLoad, Quadrotor, QuadrotorParams


def test_free_fall_and_ground_rest() -> None:
    quad = Quadrotor()
    quad.state.position_m = np.array([0.0, 0.0, 10.0])
    for _ in range(1000):
        quad.step(0.001, np.zeros(4))
    # 1 s of free fall from rest with linear drag k = c/m: z = z0 − (g/k)t + (g/k²)(1 − e^{−kt}).
    k = quad.params.linear_drag_n_per_m_s / quad.params.mass_kg
    expected = 10.0 - GRAVITY / k + GRAVITY / k**2 * (1.0 - np.exp(-k))
    assert abs(quad.state.position_m[2] - expected) < 0.01
    for _ in range(3000):
        quad.step(0.001, np.zeros(4))
    assert quad.state.on_ground and quad.state.position_m[2] == 0.0


def test_hover_fraction_matches_weight() -> None:
    p = QuadrotorParams()
    quad = Quadrotor(p)
    quad.state.position_m = np.array([0.0, 0.0, 5.0])
    hover = p.mass_kg * GRAVITY / (4 * p.max_thrust_per_motor_n)
    quad.state.motor_thrust_n = np.full(4, hover * p.max_thrust_per_motor_n)
    for _ in range(2000):
        quad.step(0.001, np.full(4, hover))
    assert abs(quad.state.velocity_m_s[2]) < 1e-9
    assert np.allclose(quad.state.attitude, np.eye(3))


def test_mixer_recovers_wrench() -> None:
    p = QuadrotorParams()
    mixer = Mixer(p)
    cmd = mixer.mix(15.0, np.array([0.05, -0.03, 0.01]))
    wrench = p.allocation() @ (cmd * p.max_thrust_per_motor_n)
    assert np.allclose(wrench, [15.0, 0.05, -0.03, 0.01], atol=1e-9)


def test_closed_loop_levels_from_a_tilt_and_rejects_arm_moment() -> None:
    p, g = QuadrotorParams(), FlightGains()
    quad, att, rate, mixer = Quadrotor(p), AttitudeController(g), RateController(g, p), Mixer(p)
    quad.state.position_m = np.array([0.0, 0.0, 20.0])
    quad.state.attitude = rot_x(0.4)
    arm = ArmLoad(0.155, np.array([0.05, 0.0, -0.3]), np.zeros(3))
    mass = p.mass_kg + arm.mass_kg
    rates_sp = np.zeros(3)
    for k in range(4000):  # 4 s at 1 kHz: attitude loop at 200 Hz, rate loop at 500 Hz
        if k % 5 == 0:
            rates_sp = att.update(quad.state.attitude, np.eye(3))
        if k % 2 == 0:
            torque = rate.update(quad.state.rates_rad_s, rates_sp, 0.002)
            cmd = mixer.mix(mass * GRAVITY / quad.state.attitude[2, 2], torque)
        quad.step(0.001, cmd, arm)
    tilt = np.degrees(np.arccos(np.clip(quad.state.attitude[2, 2], -1, 1)))
    assert tilt < 1.0


def test_position_controller_climbs_to_setpoint() -> None:
    p, g = QuadrotorParams(), FlightGains()
    quad, att, rate, mixer = Quadrotor(p), AttitudeController(g), RateController(g, p), Mixer(p)
    pos = PositionController(g, p, p.mass_kg)
    target = np.array([1.0, -0.5, 2.0])
    sp = pos.update(quad.state.position_m, quad.state.velocity_m_s, quad.state.attitude, target, None, 0.0, 0.01)
    rates_sp, cmd = np.zeros(3), np.zeros(4)
    for k in range(10000):
        if k % 10 == 0:
            s = quad.state
            sp = pos.update(s.position_m, s.velocity_m_s, s.attitude, target, None, 0.0, 0.01)
        if k % 5 == 0:
            rates_sp = att.update(quad.state.attitude, sp.attitude)
        if k % 2 == 0:
            torque = rate.update(quad.state.rates_rad_s, rates_sp, 0.002)
            cmd = mixer.mix(sp.thrust_fraction * 4 * p.max_thrust_per_motor_n, torque)
        quad.step(0.001, cmd)
    assert np.linalg.norm(quad.state.position_m - target) < 0.05


def test_thrust_axis_attitude_is_rotation() -> None:
    R = attitude_from_thrust_axis(np.array([0.2, -0.1, 1.0]), 0.7)
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)


def _reference_step(quad: Quadrotor, dt: float, cmd: np.ndarray, arm: ArmLoad) -> None:
    """The airframe's equations in plain numpy (what the scalar step must reproduce)."""
    p, s = quad.params, quad.state
    s.motor_thrust_n = s.motor_thrust_n + (np.clip(cmd, 0, 1) * p.max_thrust_per_motor_n - s.motor_thrust_n) * (
        1.0 - np.exp(-dt / p.motor_time_constant_s)
    )
    wrench = p.allocation() @ s.motor_thrust_n
    R, w, inertia, g = s.attitude, s.rates_rad_s, np.array(p.inertia_kg_m2), np.array([0.0, 0.0, GRAVITY])
    reaction = -arm.mass_kg * arm.com_accel_m_s2
    torque = wrench[1:] - p.angular_drag_nm_per_rad_s * w + np.cross(arm.com_m, R.T @ (-arm.mass_kg * g) + reaction)
    drag = p.linear_drag_n_per_m_s * (s.velocity_m_s - quad.wind_m_s)
    force = R @ (np.array([0.0, 0.0, wrench[0]]) + reaction) - drag
    accel = force / (p.mass_kg + arm.mass_kg) - g
    s.specific_force_m_s2 = R.T @ (accel + g)
    s.rates_rad_s = w + (torque - np.cross(w, inertia * w)) / inertia * dt
    s.attitude = R @ Rotation.from_rotvec(s.rates_rad_s * dt).as_matrix()
    s.velocity_m_s = s.velocity_m_s + accel * dt
    s.position_m = s.position_m + s.velocity_m_s * dt


def test_scalar_step_matches_the_rigid_body_equations() -> None:
    rng = np.random.default_rng(7)
    fast, ref = Quadrotor(), Quadrotor()
    for q in (fast, ref):
        q.state.position_m = np.array([0.0, 0.0, 50.0])
        q.state.attitude = rot_x(0.3)
        q.wind_m_s = np.array([1.0, -0.5, 0.2])
    for _ in range(500):
        cmd = rng.uniform(0.2, 0.8, 4)
        arm = ArmLoad(0.155, rng.normal(0.0, 0.1, 3), rng.normal(0.0, 2.0, 3))
        fast.step(0.001, cmd, arm)
        _reference_step(ref, 0.001, cmd, arm)
    a, b = fast.state, ref.state
    assert np.abs(a.rates_rad_s).max() > 0.1  # the loads really spun it up
    for x, y in ((a.position_m, b.position_m), (a.velocity_m_s, b.velocity_m_s), (a.attitude, b.attitude),
                 (a.rates_rad_s, b.rates_rad_s), (a.specific_force_m_s2, b.specific_force_m_s2)):  # fmt: skip
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)


def test_step_loaded_is_step_with_the_arm_load_as_floats() -> None:
    """The World's 1 kHz path (the load as floats) steps the airframe exactly as step() with an ArmLoad."""
    rng = np.random.default_rng(7)
    a, b = Quadrotor(), Quadrotor()
    for q in (a, b):
        q.state.position_m = np.array([0.0, 0.0, 20.0])
        q.state.attitude = rot_x(0.3)
    for _ in range(500):
        cmd = rng.uniform(-0.1, 1.1, 4)
        com, accel = rng.normal(0.0, 0.2, 3), rng.normal(0.0, 2.0, 3)
        a.step(0.001, cmd, ArmLoad(0.155, com, accel))
        cx, cy, cz = com.tolist()
        ax, ay, az = accel.tolist()
        b.step_loaded(0.001, cmd, (0.155, (cx, cy, cz), (ax, ay, az)))
    for name in ("position_m", "velocity_m_s", "attitude", "rates_rad_s", "motor_thrust_n", "specific_force_m_s2"):
        assert np.array_equal(getattr(a.state, name), getattr(b.state, name)), name
