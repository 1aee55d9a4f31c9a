"""UAV position loop closed around the emulated flight board's attitude/rate loops and the airframe model."""

from __future__ import annotations

import numpy as np

from aet_rt.control.uav import (
    HoverThrustEstimator,
    UavGains,
    UavPositionController,
    UavReference,
    quaternion_from_matrix,
)
from aet_rt.kinematics.so3 import exp_so3, rot_x, rot_z
from aet_rt.sim.flight_board.control import AttitudeController, FlightGains, Mixer, RateController
from aet_rt.sim.quadrotor import GRAVITY, ArmLoad, Quadrotor, QuadrotorParams


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def test_quaternion_roundtrip() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        R = exp_so3(rng.normal(size=3) * 2.0)
        assert np.allclose(_quat_to_matrix(quaternion_from_matrix(R)), R, atol=1e-12)


def _fly(trajectory, seconds: float, arm: ArmLoad | None = None, hover_guess: float = 0.42):
    params = QuadrotorParams()
    quad = Quadrotor(params)
    quad.state.position_m = np.array(trajectory(0.0)[0])
    quad.state.on_ground = False
    fg = FlightGains()
    att, rate, mixer = AttitudeController(fg), RateController(fg, params), Mixer(params)
    hover = HoverThrustEstimator(initial=hover_guess)
    ctrl = UavPositionController(UavGains(), hover)
    max_total = 4 * params.max_thrust_per_motor_n
    rates_sp, cmd, target = np.zeros(3), np.zeros(4), None
    errors = []
    last_v = quad.state.velocity_m_s.copy()
    for k in range(int(seconds * 1000)):
        t = k * 0.001
        s = quad.state
        if k % 10 == 0:
            p, v, a = trajectory(t)
            accel_meas = (s.velocity_m_s - last_v) / 0.01
            last_v = s.velocity_m_s.copy()
            if target is not None and k > 0:
                hover.update(target.thrust, float(accel_meas[2]), float(s.attitude[2, 2]))
            target = ctrl.update(s.position_m, s.velocity_m_s, s.attitude, UavReference(p, v, a), 0.01)
            errors.append(np.linalg.norm(s.position_m - p))
        if k % 5 == 0:
            rates_sp = att.update(s.attitude, _quat_to_matrix(target.quaternion_wxyz))
        if k % 2 == 0:
            torque = rate.update(s.rates_rad_s, rates_sp, 0.002)
            cmd = mixer.mix(target.thrust * max_total, torque)
        quad.step(0.001, cmd, arm)
    return np.array(errors), hover


def _circle(t: float):
    r, w = 1.0, 2 * np.pi / 8.0
    p = np.array([r * np.cos(w * t), r * np.sin(w * t), 2.0])
    v = np.array([-r * w * np.sin(w * t), r * w * np.cos(w * t), 0.0])
    a = np.array([-r * w * w * np.cos(w * t), -r * w * w * np.sin(w * t), 0.0])
    return p, v, a


def test_circle_tracking_rmse_under_5_cm_with_hover_learning() -> None:
    errors, hover = _fly(_circle, 24.0)
    steady = errors[len(errors) // 3:]
    assert np.sqrt(np.mean(steady**2)) < 0.05
    true_hover = QuadrotorParams().mass_kg * GRAVITY / (4 * QuadrotorParams().max_thrust_per_motor_n)
    assert abs(hover.hover - true_hover) < 0.02


def test_hover_with_offset_arm_holds_position() -> None:
    arm = ArmLoad(0.155, np.array([0.12, -0.05, -0.35]), np.zeros(3))
    errors, _ = _fly(lambda t: (np.array([0.0, 0.0, 2.0]), np.zeros(3), np.zeros(3)), 10.0, arm, 0.47)
    assert np.max(errors[len(errors) // 2:]) < 0.03


def test_tilt_limit_is_respected() -> None:
    ctrl = UavPositionController(UavGains(max_tilt_rad=0.3), HoverThrustEstimator())
    out = ctrl.update(np.zeros(3), np.zeros(3), np.eye(3),
                      UavReference(np.array([50.0, 0.0, 0.0]), np.zeros(3), np.zeros(3)), 0.01)
    R = _quat_to_matrix(out.quaternion_wxyz)
    assert out.tilt_limited and np.degrees(np.arccos(R[2, 2])) <= np.degrees(0.3) + 1e-6
    assert rot_x(0.0).shape == rot_z(0.0).shape
