"""The arm feed-forward: its moment and COM acceleration against the arm model, and the attitude offset against
the emulated flight board's own attitude and rate loops."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aet_rt.config import load_config
from aet_rt.control.arm_feed_forward import (
    ArmFeedForwardEstimator,
    ArmFeedForwardLoop,
    BoardAttitudeModel,
    MomentOffset,
    offset_attitude,
)
from aet_rt.control.arm_response import SIM_ARM_RESPONSE
from aet_rt.control.uav import AttitudeCommand
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.sim.flight_board.control import AttitudeController, FlightGains, RateController
from aet_rt.sim.quadrotor import GRAVITY, QuadrotorParams

SIM = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return ArmModel.from_config(load_config(SIM))


def _d(model: ArmModel, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    return np.asarray(model.motors_from_shape(ArmConfiguration.from_alpha_beta(alpha, beta))) * 1e-3


def test_settled_arm_gives_its_gravity_moment_in_body_axes(model: ArmModel) -> None:
    est = ArmFeedForwardEstimator(model, SIM_ARM_RESPONSE)
    R = Rotation.from_euler("xyz", [0.1, -0.05, 0.7]).as_matrix()
    d = _d(model, np.array([0.5, 0.3, 0.2]), np.array([0.4, 2.0, -1.0]))
    for k in range(300):  # 3 s: the modelled arm settles on the reels' shape (with its sag)
        ff = est.update(d, R, k * 0.01)
    expected = R.T @ np.asarray(model.com_moment(est.response.shape, R))
    assert np.linalg.norm(expected) > 0.05  # a real moment (N·m), not a zero compared with zero
    assert np.allclose(ff.com_moment_body_nm, expected, atol=1e-6)
    assert np.allclose(ff.com_accel_world_m_s2, 0.0, atol=1e-4)
    assert ff.mass_kg == pytest.approx(model.mass_kg)


def test_com_acceleration_is_the_modelled_arms(model: ArmModel) -> None:
    est = ArmFeedForwardEstimator(model, SIM_ARM_RESPONSE)
    R = Rotation.from_euler("xyz", [0.0, 0.1, 0.3]).as_matrix()
    R_VB, t_VB = model.T_VB[:3, :3], model.T_VB[:3, 3]
    coms, accels = [], []
    for k in range(200):
        a = 0.6 * (1 - math.cos(2 * math.pi * k * 0.01 / 1.5)) / 2  # a 1.5 s out-and-back swing of section 1
        ff = est.update(_d(model, np.array([a, a / 2, 0.0]), np.zeros(3)), R, k * 0.01)
        coms.append(R @ (R_VB @ np.asarray(model.com(est.response.shape)) + t_VB))
        accels.append(ff.com_accel_world_m_s2)
    c, acc = np.asarray(coms), np.asarray(accels)
    # The COM's acceleration along the modelled motion, from the model's own (numpy) COM, central differences;
    # the feed-forward's is one tick late, and its rotation to world axes ignores the airframe's own turning.
    fd = (c[2:] - 2 * c[1:-1] + c[:-2]) / 0.01**2
    peak = np.abs(fd).max()
    assert peak > 0.1  # m/s²: the swing accelerates the COM
    assert np.abs(acc[2:] - fd).max() < 1e-6 * peak
    assert np.abs(acc[1:-1] - fd).max() < 0.2 * peak  # one tick late is close to now: the motion is smooth
    assert np.allclose(acc[:2], 0.0)  # no acceleration before three ticks of history


def test_offset_turns_the_moment_into_torque_on_the_emulated_board() -> None:
    """One airframe axis on the emulator's attitude (200 Hz) and rate (500 Hz) loops, 1 kHz rigid body."""
    p, gains = QuadrotorParams(), FlightGains()
    board = BoardAttitudeModel.from_gains(p.inertia_kg_m2, gains.attitude_p[0], gains.rate_p[0], gains.rate_i[0])
    J = np.array(p.inertia_kg_m2)

    def worst_tilt_deg(use_offset: bool) -> float:
        att, rate, offset = AttitudeController(gains), RateController(gains, p), MomentOffset(board)
        R, omega, rates_sp, delta, torque = np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
        worst = 0.0
        for k in range(4000):
            t = k * 1e-3
            s = (1 - math.cos(2 * math.pi * t / 2.0)) / 2  # a 2 s swing: the arm's moment on the body
            arm = np.array([0.15 * s, -0.05 * math.sin(2 * math.pi * t / 2.0), 0.0])
            if k % 10 == 0 and use_offset:
                delta = offset.update(-arm, 0.01)
            if k % 5 == 0:
                rates_sp = att.update(R, Rotation.from_rotvec(delta).as_matrix())
            if k % 2 == 0:
                torque = rate.update(omega, rates_sp, 0.002)
            omega = omega + (torque + arm) / J * 1e-3
            R = R @ Rotation.from_rotvec(omega * 1e-3).as_matrix()
            worst = max(worst, math.degrees(math.acos(min(1.0, R[2, 2]))))
        return worst

    without, with_offset = worst_tilt_deg(False), worst_tilt_deg(True)
    assert without > 1.0  # the board alone lets the swing tilt the airframe
    assert with_offset < 0.2 * without


def test_offset_is_clipped_and_the_board_integrator_takes_a_step_over() -> None:
    board = BoardAttitudeModel((2.0, 2.0), (1.8, 1.8), max_offset_rad=0.05)
    m = MomentOffset(board)
    assert np.allclose(m.update(np.array([0.0, 0.0, 0.0]), 0.01), 0.0)
    first = m.update(np.array([0.2, -0.06, 0.0]), 0.01)  # a step: 0.1 rad asked on x, clipped
    assert first[0] == pytest.approx(0.05) and first[1] == pytest.approx(-0.03) and first[2] == 0.0
    for _ in range(2000):  # 20 s: the modelled integrator holds the step, the offset fades
        last = m.update(np.array([0.2, -0.06, 0.0]), 0.01)
    assert np.allclose(last, 0.0, atol=1e-4)


def test_offset_attitude_rotates_in_body_axes() -> None:
    R_sp = Rotation.from_euler("xyz", [0.05, -0.1, 1.2])
    q = R_sp.as_quat(scalar_first=True)
    target = AttitudeCommand(q, 0.5, np.zeros(3), False, False)
    delta = np.array([0.02, -0.03, 0.0])
    out = offset_attitude(target, delta)
    expected = (R_sp * Rotation.from_rotvec(delta)).as_matrix()
    got = Rotation.from_quat(out.quaternion_wxyz, scalar_first=True).as_matrix()
    assert np.allclose(got, expected, atol=1e-12) and out.quaternion_wxyz[0] >= 0.0
    assert out.thrust == 0.5 and offset_attitude(target, np.zeros(3)) is target


def test_loop_without_a_reading_gives_none_and_restarts_settled(model: ArmModel) -> None:
    board = BoardAttitudeModel((2.0, 2.0), (1.8, 1.8))
    loop = ArmFeedForwardLoop(model, SIM_ARM_RESPONSE, board)
    assert loop.update(None, np.eye(3), 0.0) is None
    assert loop.update(np.full(6, np.nan), np.eye(3), 0.01) is None
    d = _d(model, np.array([0.6, 0.0, 0.0]), np.zeros(3))
    ff = loop.update(d, np.eye(3), 0.02)  # the first reading: the arm is taken as settled there
    assert ff is not None and np.allclose(ff.com_accel_world_m_s2, 0.0, atol=1e-9)
    assert np.linalg.norm(ff.com_moment_body_nm[:2]) > 0.02 * GRAVITY * model.mass_kg  # COM > 2 cm off-centre
    target = AttitudeCommand(np.array([1.0, 0.0, 0.0, 0.0]), 0.5, np.array([0.1, 0.0, 0.0]), False, False)
    assert loop.apply(target, None, 0.01, max_tilt_rad=0.5) is target
