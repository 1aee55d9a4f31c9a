"""UAV position/velocity loop at 100 Hz: attitude + collective-thrust set-points for the flight board.

Frames: world I z up, body V x forward / y left / z up (docs/arm-model.md#frames). Feed-forward of the arm: the reaction
of its predicted motion (−m_arm·ä_com) enters the thrust vector; its centre-of-mass moment is returned as a body
torque feed-forward for boards that accept one. Thrust is normalised by the hover-thrust estimate, so the loop
needs no mass or motor constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.numpy_twins import clip_float, cross3

FloatArray = NDArray[np.float64]
GRAVITY = 9.80665


@dataclass(frozen=True, slots=True)
class UavGains:
    position_p: tuple[float, float, float] = (1.6, 1.6, 2.0)  # 1/s
    velocity_p: tuple[float, float, float] = (3.2, 3.2, 4.0)  # 1/s
    velocity_i: tuple[float, float, float] = (0.6, 0.6, 1.0)  # 1/s²
    integrator_limit_m_s2: float = 2.0
    max_tilt_rad: float = 0.5
    max_speed_m_s: float = 2.0
    thrust_min: float = 0.1
    thrust_max: float = 0.9


@dataclass(frozen=True, slots=True)
class UavReference:
    position_m: FloatArray
    velocity_m_s: FloatArray
    acceleration_m_s2: FloatArray
    yaw_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class ArmFeedForward:
    mass_kg: float
    com_accel_world_m_s2: FloatArray  # predicted acceleration of the arm's COM relative to the UAV, world frame
    com_moment_body_nm: FloatArray  # the arm's gravity moment about the UAV centre, body frame


@dataclass(frozen=True, slots=True)
class AttitudeCommand:
    quaternion_wxyz: FloatArray  # R_I^V as a unit quaternion (w, x, y, z)
    thrust: float  # 0..1 collective
    torque_ff_nm: FloatArray
    tilt_limited: bool
    thrust_limited: bool


def quaternion_from_matrix(R: FloatArray) -> FloatArray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method, w ≥ 0)."""
    tr = float(np.trace(R))
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.empty(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = q / np.linalg.norm(q)
    out: FloatArray = q if q[0] >= 0.0 else -q
    return out


class HoverThrustEstimator:
    """One-state Kalman filter of the thrust fraction that hovers (PX4's hover-thrust estimator, simplified)."""

    def __init__(self, initial: float = 0.5, variance: float = 0.01, process_noise: float = 1e-5,
                 accel_noise: float = 0.5) -> None:
        self.hover = initial
        self._p = variance
        self._q = process_noise
        self._r = accel_noise

    def update(self, thrust_applied: float, vertical_accel_m_s2: float, tilt_cos: float) -> float:
        """Fuse one sample: collective ``thrust_applied`` produced ``vertical_accel`` (world z, gravity removed)."""
        if not (0.0 < thrust_applied <= 1.0) or tilt_cos < 0.5 or not np.isfinite(vertical_accel_m_s2):
            return self.hover
        self._p += self._q
        # Model: a_z = g·(T·cosθ / T_hover − 1); linearised around the current estimate.
        predicted = GRAVITY * (thrust_applied * tilt_cos / self.hover - 1.0)
        h = -GRAVITY * thrust_applied * tilt_cos / self.hover**2
        s = h * self._p * h + self._r
        k = self._p * h / s
        self.hover = clip_float(float(self.hover + k * (vertical_accel_m_s2 - predicted)), 0.1, 0.9)
        self._p = (1.0 - k * h) * self._p
        return self.hover


class UavPositionController:
    def __init__(self, gains: UavGains, hover: HoverThrustEstimator) -> None:
        self.gains = gains
        self.hover = hover
        self._integral = np.zeros(3)

    def reset(self) -> None:
        self._integral[:] = 0.0

    def update(self, position: FloatArray, velocity: FloatArray, R: FloatArray, sp: UavReference, dt: float,
               arm: ArmFeedForward | None = None, total_mass_kg: float = 1.8) -> AttitudeCommand:
        g = self.gains
        v_sp = np.asarray(sp.velocity_m_s) + np.asarray(g.position_p) * (np.asarray(sp.position_m) - position)
        speed = float(np.linalg.norm(v_sp))
        if speed > g.max_speed_m_s:
            v_sp = v_sp * (g.max_speed_m_s / speed)
        v_err = v_sp - velocity
        self._integral = (self._integral + np.asarray(g.velocity_i) * v_err * dt).clip(
            -g.integrator_limit_m_s2, g.integrator_limit_m_s2)
        accel = np.asarray(sp.acceleration_m_s2) + np.asarray(g.velocity_p) * v_err + self._integral
        if arm is not None:
            # The arm's predicted motion pushes back on the airframe: pre-compensate its reaction.
            accel = accel + arm.mass_kg / total_mass_kg * np.asarray(arm.com_accel_world_m_s2)
        thrust_vec = accel + np.array([0.0, 0.0, GRAVITY])
        thrust_vec[2] = max(thrust_vec[2], 0.2 * GRAVITY)
        horizontal = float(np.linalg.norm(thrust_vec[:2]))
        limit = thrust_vec[2] * np.tan(g.max_tilt_rad)
        tilt_limited = horizontal > limit
        if tilt_limited:
            thrust_vec[:2] *= limit / horizontal
        R_sp = attitude_from_thrust_axis(thrust_vec, sp.yaw_rad)
        thrust = float(np.dot(thrust_vec, R[:, 2])) / GRAVITY * self.hover.hover
        clipped = clip_float(thrust, g.thrust_min, g.thrust_max)
        torque_ff = np.zeros(3) if arm is None else -np.asarray(arm.com_moment_body_nm, dtype=np.float64)
        return AttitudeCommand(quaternion_from_matrix(R_sp), clipped, torque_ff, tilt_limited, clipped != thrust)


def attitude_from_thrust_axis(z_axis: FloatArray, yaw: float) -> FloatArray:
    """R_I^V with body z along ``z_axis`` and yaw ``yaw``: body y ⊥ (cos yaw, sin yaw, 0)."""
    z = z_axis / np.linalg.norm(z_axis)
    x_c = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    y = cross3(z, x_c)
    y /= np.linalg.norm(y)
    return np.column_stack([cross3(y, z), y, z])
