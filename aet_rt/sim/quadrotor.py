"""Rigid-body quadrotor with first-order motors, drag, wind, ground contact and the arm's load on the body.

Frames (KINEMATICS.md §1): world I with z up, body V with x forward, y left, z up (thrust along +z_V). The
flight-board emulator converts to MAVLink's NED/FRD at its edge. Seeded and deterministic: the only randomness
is the wind gust generator, drawn from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.so3 import exp_so3, skew

FloatArray = NDArray[np.float64]
GRAVITY = 9.80665

# X configuration, FLU body: front-left, back-right spin CCW seen from above (positive yaw reaction), the
# other two CW. Columns: motor position x, y and spin sign.
_X_LAYOUT = np.array(
    [
        [1.0, 1.0, 1.0],  # front-left, CCW
        [-1.0, -1.0, 1.0],  # back-right, CCW
        [1.0, -1.0, -1.0],  # front-right, CW
        [-1.0, 1.0, -1.0],  # back-left, CW
    ]
)


@dataclass(frozen=True, slots=True)
class QuadrotorParams:
    """Airframe constants; defaults are the AET (318 mm frame, 1.8 kg with the arm, hover near 50 %)."""

    mass_kg: float = 1.645  # the airframe without the arm's moving sections
    inertia_kg_m2: tuple[float, float, float] = (0.016, 0.016, 0.028)
    arm_length_m: float = 0.159
    max_thrust_per_motor_n: float = 8.83
    torque_per_thrust_m: float = 0.016
    motor_time_constant_s: float = 0.02
    linear_drag_n_per_m_s: float = 0.25
    angular_drag_nm_per_rad_s: float = 0.002

    def allocation(self) -> FloatArray:
        """Map per-motor thrust (N, 4) to (collective N, τx, τy, τz N·m) in the body frame."""
        d = self.arm_length_m / np.sqrt(2.0)
        x, y, spin = _X_LAYOUT[:, 0] * d, _X_LAYOUT[:, 1] * d, _X_LAYOUT[:, 2]
        return np.vstack([np.ones(4), y, -x, spin * self.torque_per_thrust_m])


@dataclass(frozen=True, slots=True)
class ArmLoad:
    """What the arm does to the airframe at one instant, in the body frame V.

    ``com_m``: the arm's centre of mass relative to the UAV centre; ``com_accel_m_s2``: its acceleration relative
    to the body (from the arm's motion); ``mass_kg``: the moving mass.
    """

    mass_kg: float
    com_m: FloatArray
    com_accel_m_s2: FloatArray


@dataclass(slots=True)
class QuadrotorState:
    position_m: FloatArray = field(default_factory=lambda: np.zeros(3))
    velocity_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    attitude: FloatArray = field(default_factory=lambda: np.eye(3))  # R_I^V (body to world)
    rates_rad_s: FloatArray = field(default_factory=lambda: np.zeros(3))  # body frame
    motor_thrust_n: FloatArray = field(default_factory=lambda: np.zeros(4))
    on_ground: bool = True
    specific_force_m_s2: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, GRAVITY]))


class Quadrotor:
    """Integrates the airframe with a fixed step; motor commands are thrust fractions in [0, 1]."""

    def __init__(self, params: QuadrotorParams | None = None, *, ground_z_m: float = 0.0) -> None:
        self.params = params or QuadrotorParams()
        self.state = QuadrotorState()
        self.ground_z_m = ground_z_m
        self._alloc = self.params.allocation()
        self._inertia = np.array(self.params.inertia_kg_m2)
        self.wind_m_s = np.zeros(3)

    @property
    def allocation_matrix(self) -> FloatArray:
        return self._alloc

    def step(self, dt: float, motor_commands: FloatArray, arm: ArmLoad | None = None) -> None:
        """Advance by ``dt`` seconds with motor commands (4,) in [0, 1] (thrust fraction of the maximum)."""
        p, s = self.params, self.state
        cmd = np.clip(np.nan_to_num(np.asarray(motor_commands, dtype=np.float64)), 0.0, 1.0)
        target = cmd * p.max_thrust_per_motor_n
        blend = 1.0 - np.exp(-dt / p.motor_time_constant_s)
        s.motor_thrust_n = s.motor_thrust_n + (target - s.motor_thrust_n) * blend
        wrench = self._alloc @ s.motor_thrust_n
        R = s.attitude
        force_body = np.array([0.0, 0.0, wrench[0]])
        torque_body = wrench[1:].copy() - p.angular_drag_nm_per_rad_s * s.rates_rad_s
        total_mass = p.mass_kg
        force_world = R @ force_body - p.linear_drag_n_per_m_s * (s.velocity_m_s - self.wind_m_s)
        if arm is not None:
            total_mass += arm.mass_kg
            arm_gravity_body = R.T @ np.array([0.0, 0.0, -arm.mass_kg * GRAVITY])
            reaction_body = -arm.mass_kg * np.asarray(arm.com_accel_m_s2)
            torque_body += np.cross(arm.com_m, arm_gravity_body + reaction_body)
            force_world += R @ reaction_body
        accel = force_world / total_mass - np.array([0.0, 0.0, GRAVITY])
        s.specific_force_m_s2 = R.T @ (accel + np.array([0.0, 0.0, GRAVITY]))
        w = s.rates_rad_s
        w_dot = (torque_body - np.cross(w, self._inertia * w)) / self._inertia
        s.rates_rad_s = w + w_dot * dt
        s.attitude = R @ exp_so3(s.rates_rad_s * dt)
        s.velocity_m_s = s.velocity_m_s + accel * dt
        s.position_m = s.position_m + s.velocity_m_s * dt
        self._ground_contact()

    def _ground_contact(self) -> None:
        s = self.state
        if s.position_m[2] > self.ground_z_m:
            s.on_ground = False
            return
        # Resting on the ground: no penetration, no sliding, the ground reaction levels the airframe.
        s.position_m[2] = self.ground_z_m
        if s.velocity_m_s[2] < 0.0:
            s.velocity_m_s = np.zeros(3)
        s.velocity_m_s[:2] = 0.0
        s.rates_rad_s = np.zeros(3)
        yaw = np.arctan2(s.attitude[1, 0], s.attitude[0, 0])
        s.attitude = exp_so3(np.array([0.0, 0.0, yaw]))
        s.on_ground = True
        s.specific_force_m_s2 = np.array([0.0, 0.0, GRAVITY])


def body_rate_matrix(w: FloatArray) -> FloatArray:
    """[ω]× — exposed for emulators that integrate attitude themselves."""
    return skew(np.asarray(w, dtype=np.float64))
