"""The arm's feed-forward to the UAV loop at 100 Hz: its moment on the airframe and the reaction of its motion.

:class:`ArmFeedForwardEstimator` follows the physical arm with :class:`ArmResponseModel` (the sections lag the
reels) and from the modelled w gives the arm's COM, its acceleration relative to the airframe (the second
difference of the modelled COM, one tick late: one COM evaluation per tick, and the modelled motion is smooth) and
the moment the arm exerts about the UAV centre (gravity and reaction, docs/arm-model.md#centre-of-mass) as an
:class:`ArmFeedForward` for :class:`UavPositionController`.

SET_ATTITUDE_TARGET carries no torque, and PX4 ignores its roll/pitch rates when an attitude is given, so the
moment reaches the board as an attitude offset. The board's loops make torque J·k_rate·(k_att·e − ω) + I with a
rate integrator İ = J·k_i·(k_att·e − ω). Holding the airframe level (ω = 0) against a feed-forward torque τ needs
the attitude error e = (τ − I)/(J·k_rate·k_att) while the board's integrator drifts towards τ with time constant
k_rate/k_i. :class:`MomentOffset` runs that integrator model and returns e: the changing part of the moment is
produced at once, the steady part is left to the board's integrator, which holds it anyway. Its accuracy is that
of the board's gains and inertia in the configuration. The offset comes after the position loop's tilt clip, so
:class:`ArmFeedForwardLoop` clips the offset set-point's tilt again (:func:`limit_tilt`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from aet_rt.control.arm_response import ArmResponse, ArmResponseModel
from aet_rt.control.uav import (
    GRAVITY,
    ArmFeedForward,
    AttitudeCommand,
    attitude_from_thrust_axis,
    quaternion_from_matrix,
)
from aet_rt.kinematics.disk_frames import ArmConstants, arm_frames_scalar
from aet_rt.kinematics.mat3 import Mat3, Vec3, as_mat3, mat_vec
from aet_rt.kinematics.model import ArmModel

FloatArray = NDArray[np.float64]
GAP_S = 0.05  # a longer pause between updates: the arm is taken as settled again
TILT_TOLERANCE_RAD = 1e-9  # the position loop's own clip lands on the limit up to rounding: leave that target be


@dataclass(frozen=True, slots=True)
class BoardAttitudeModel:
    """The flight board's roll/pitch attitude P and rate PI loops, as torque per attitude error."""

    stiffness_nm_per_rad: tuple[float, float]  # J·k_rate·k_att, roll and pitch
    integrator_time_s: tuple[float, float]  # k_rate/k_i: how fast the board's integrator takes a torque over
    max_offset_rad: float = math.radians(5.0)

    def __post_init__(self) -> None:
        if min(*self.stiffness_nm_per_rad, *self.integrator_time_s) <= 0.0 or not self.max_offset_rad > 0.0:
            raise ValueError("stiffness, integrator time and offset limit must be positive")

    @classmethod
    def from_gains(cls, inertia_kg_m2: tuple[float, float, float], attitude_p: float, rate_p: float,
                   rate_i: float, max_offset_rad: float = math.radians(5.0)) -> BoardAttitudeModel:
        """From inertia-scaled gains (rad/s per rad, rad/s² per rad/s, rad/s³ per rad/s)."""
        jx, jy = inertia_kg_m2[0], inertia_kg_m2[1]
        tau_i = rate_p / rate_i if rate_i > 0.0 else math.inf
        return cls((jx * rate_p * attitude_p, jy * rate_p * attitude_p), (tau_i, tau_i), max_offset_rad)


class MomentOffset:
    """Body torque feed-forward → roll/pitch attitude offset the board turns into that torque (module doc)."""

    def __init__(self, board: BoardAttitudeModel) -> None:
        self.board = board
        self._held: FloatArray | None = None  # the modelled board integrator's share of the feed-forward, N·m

    @property
    def board(self) -> BoardAttitudeModel:
        return self._board

    @board.setter
    def board(self, board: BoardAttitudeModel) -> None:
        """New gains (a reload) at a tick boundary; the integrator model keeps its state."""
        self._board = board
        self._k = np.array(board.stiffness_nm_per_rad)
        self._tau = np.array(board.integrator_time_s)

    def reset(self) -> None:
        self._held = None

    def update(self, torque_body_nm: FloatArray, dt: float) -> FloatArray:
        """Offset (3,) rad, body axes (yaw 0), to add to the attitude set-point for ``torque_body_nm``."""
        tau = np.asarray(torque_body_nm, dtype=np.float64)[:2]
        if self._held is None:  # start settled: the board's integrator holds what there is
            self._held = tau.copy()
        offset = ((tau - self._held) / self._k).clip(-self.board.max_offset_rad, self.board.max_offset_rad)
        # The board integrates what the offset actually asks for (clipped), over its time constant.
        self._held = self._held + (1.0 - np.exp(-dt / self._tau)) * self._k * offset
        return np.array([offset[0], offset[1], 0.0])


def offset_attitude(target: AttitudeCommand, offset_body_rad: FloatArray) -> AttitudeCommand:
    """The target with its attitude rotated by the body-axis offset: q ⊗ exp(offset/2)."""
    v = np.asarray(offset_body_rad, dtype=np.float64)
    angle = float(np.linalg.norm(v))
    if angle == 0.0:
        return target
    w0, x0, y0, z0 = (float(c) for c in target.quaternion_wxyz)
    s = math.sin(0.5 * angle) / angle
    w1, x1, y1, z1 = math.cos(0.5 * angle), v[0] * s, v[1] * s, v[2] * s
    q = np.array([w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1, w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
                  w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1, w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1])
    q /= np.linalg.norm(q)
    return replace(target, quaternion_wxyz=q if q[0] >= 0.0 else -q)


def limit_tilt(target: AttitudeCommand, max_tilt_rad: float) -> AttitudeCommand:
    """The target with its tilt (body z from vertical) clipped to ``max_tilt_rad``, yaw kept.

    Yaw is the position loop's (:func:`attitude_from_thrust_axis`), so a clipped target is the one that loop makes
    for the clipped thrust axis. The collective thrust stays: it is the thrust vector's share along the measured
    body z (:class:`UavPositionController`), which the set-point's clip does not move.
    """
    w, x, y, z = (float(c) for c in target.quaternion_wxyz)
    zx, zy, zz = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)  # body z in world
    horizontal = math.hypot(zx, zy)
    if math.atan2(horizontal, zz) <= max_tilt_rad + TILT_TOLERANCE_RAD:
        return target
    yx, yy = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)  # body y's horizontal part: y ⊥ (cos ψ, sin ψ, 0)
    yaw = math.atan2(-yx, yy)
    s = math.sin(max_tilt_rad) / horizontal
    axis = np.array([zx * s, zy * s, math.cos(max_tilt_rad)])
    q = quaternion_from_matrix(attitude_from_thrust_axis(axis, yaw))
    return replace(target, quaternion_wxyz=q, tilt_limited=True)


class ArmFeedForwardEstimator:
    """Reel displacements (m, motor order) + airframe attitude → :class:`ArmFeedForward` of the physical arm."""

    def __init__(self, model: ArmModel, response: ArmResponse) -> None:
        self.model = model
        self.response = ArmResponseModel(lambda d: model.shape_from_motors(d * 1e3), response)
        self._constants = ArmConstants.of(model.geometry)
        self._R_VB_m = model.T_VB[:3, :3].copy()
        self._R_VB: Mat3 = as_mat3(self._R_VB_m.ravel().tolist())
        tx, ty, tz = model.T_VB[:3, 3].tolist()
        self._t_VB: Vec3 = (tx, ty, tz)
        self._mass = float(model.mass_kg)
        self._last: float | None = None
        self._history: list[tuple[tuple[float, float, float], float]] = []  # (COM in V, dt before it), newest last

    def reset(self) -> None:
        self.response.reset()
        self._last = None
        self._history.clear()

    def update(self, d_m: FloatArray, R_IV: FloatArray, now: float) -> ArmFeedForward:
        """One reading of D at time ``now``; the moment is about the UAV centre, body axes; accel world axes."""
        R = np.asarray(R_IV, dtype=np.float64)
        if self._last is None or not (0.0 <= now - self._last <= GAP_S):
            self.response.reset()
            self._history.clear()
            dt = 0.0
        else:
            dt = now - self._last
        self._last = now
        R_IB = R @ self._R_VB_m
        w = np.asarray(self.response.update(d_m, dt, -R_IB[2]).w).reshape(6)  # g's direction in B: R_IBᵀ(0,0,−1)
        com = self._com_v(w)
        ax, ay, az = self._second_difference(com, dt)
        cx, cy, cz = com
        m, g = self._mass, GRAVITY
        # What the arm does to the body (as the airframe feels it): c × m(Rᵀ g − c̈), in scalars (np.cross is slow)
        fx, fy, fz = -m * (g * R[2, 0] + ax), -m * (g * R[2, 1] + ay), -m * (g * R[2, 2] + az)
        moment = np.array([cy * fz - cz * fy, cz * fx - cx * fz, cx * fy - cy * fx])
        return ArmFeedForward(m, R @ np.array([ax, ay, az]), moment)

    def _second_difference(self, com: tuple[float, float, float], dt: float) -> tuple[float, float, float]:
        """c̈ of the modelled COM over its last three ticks (one tick late; one COM evaluation per tick)."""
        if dt <= 0.0:
            self._history.clear()
        hist = self._history
        hist.append((com, dt))
        if len(hist) > 3:
            del hist[0]
        if len(hist) < 3:
            return (0.0, 0.0, 0.0)
        (c0, _), (c1, h1), (c2, h2) = hist
        k = 2.0 / (h1 + h2)
        ax, ay, az = (k * ((b2 - b1) / h2 - (b1 - b0) / h1) for b0, b1, b2 in zip(c0, c1, c2, strict=True))
        return ax, ay, az

    def _com_v(self, w: FloatArray) -> tuple[float, float, float]:
        """The arm's COM in V (scalar: three of these per tick)."""
        bx, by, bz = arm_frames_scalar(w.tolist(), self._constants)[2]
        vx, vy, vz = mat_vec(self._R_VB, bx, by, bz)
        tx, ty, tz = self._t_VB
        return (vx + tx, vy + ty, vz + tz)


class ArmFeedForwardLoop:
    """The 100 Hz task's use of the two: the feed-forward for the position loop, the offset on its target."""

    def __init__(self, model: ArmModel, response: ArmResponse, board: BoardAttitudeModel) -> None:
        self.estimator = ArmFeedForwardEstimator(model, response)
        self.offset = MomentOffset(board)

    def update(self, d_m: FloatArray | None, R_IV: FloatArray, now: float) -> ArmFeedForward | None:
        """None (and a fresh start next time) without a finite reading of D."""
        if d_m is None or not np.all(np.isfinite(d_m)):
            self.estimator.reset()
            return None
        return self.estimator.update(d_m, R_IV, now)

    def apply(self, target: AttitudeCommand, ff: ArmFeedForward | None, dt: float, *,
              max_tilt_rad: float) -> AttitudeCommand:
        """The target with the attitude offset that makes its ``torque_ff_nm`` on the board, tilt within the limit.

        The offset comes after the position loop's tilt clip, so the sum is clipped again (:func:`limit_tilt`).
        """
        if ff is None:
            self.offset.reset()
            return limit_tilt(target, max_tilt_rad)
        return limit_tilt(offset_attitude(target, self.offset.update(target.torque_ff_nm, dt)), max_tilt_rad)
