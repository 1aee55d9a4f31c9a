"""The emulated flight board's own controllers: position (guided), attitude (200 Hz), rate (500 Hz), mixer.

These are what the autopilot emulator runs on the emulated motors, standing in for PX4/ArduPilot firmware.
Attitudes are rotation matrices R_I^V in the world-z-up / body-FLU frames of :mod:`aet_rt.sim.quadrotor`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.scalar import clip_float, cross3
from aet_rt.sim.quadrotor import GRAVITY, QuadrotorParams

FloatArray = NDArray[np.float64]


def vee(M: FloatArray) -> FloatArray:
    return np.array([M[2, 1], M[0, 2], M[1, 0]])


@dataclass(frozen=True, slots=True)
class FlightGains:
    attitude_p: tuple[float, float, float] = (7.0, 7.0, 3.0)  # rad/s per rad
    rate_p: tuple[float, float, float] = (18.0, 18.0, 8.0)  # rad/s² per rad/s (scaled by inertia)
    rate_i: tuple[float, float, float] = (10.0, 10.0, 2.0)
    rate_d: tuple[float, float, float] = (0.25, 0.25, 0.0)
    rate_integrator_limit_nm: float = 0.6  # about 30 % of the roll/pitch torque authority, as PX4 allows
    max_rate_rad_s: tuple[float, float, float] = (3.5, 3.5, 2.0)
    position_p: float = 1.2  # 1/s
    velocity_p: float = 3.0  # 1/s
    velocity_i: float = 0.4
    max_tilt_rad: float = 0.6
    max_speed_m_s: float = 3.0


class AttitudeController:
    """Geometric attitude P loop: desired rotation → body-rate set-point (rad/s)."""

    def __init__(self, gains: FlightGains) -> None:
        self._kp = np.array(gains.attitude_p)
        self._limit = np.array(gains.max_rate_rad_s)

    def update(self, R: FloatArray, R_sp: FloatArray, yaw_rate_ff: float = 0.0) -> FloatArray:
        e_R = 0.5 * vee(R_sp.T @ R - R.T @ R_sp)
        rates = -self._kp * e_R
        rates[2] += yaw_rate_ff
        out: FloatArray = rates.clip(-self._limit, self._limit)  # np.clip's ufunc, without its wrapper
        return out


class RateController:
    """Body-rate PID with integrator clamp, output as body torque (N·m) through the airframe inertia."""

    def __init__(self, gains: FlightGains, params: QuadrotorParams) -> None:
        self._kp, self._ki, self._kd = (np.array(g) for g in (gains.rate_p, gains.rate_i, gains.rate_d))
        self._limit = gains.rate_integrator_limit_nm
        self._inertia = np.array(params.inertia_kg_m2)
        self._integral = np.zeros(3)  # the integrator's torque contribution, N·m
        self._last_error = np.zeros(3)

    def reset(self) -> None:
        self._integral[:] = 0.0
        self._last_error[:] = 0.0

    def update(self, rates: FloatArray, rates_sp: FloatArray, dt: float, *, integrate: bool = True) -> FloatArray:
        error = np.asarray(rates_sp) - np.asarray(rates)
        if integrate and dt > 0.0:
            step = self._inertia * self._ki * error * dt
            self._integral = (self._integral + step).clip(-self._limit, self._limit)
        derivative = (error - self._last_error) / dt if dt > 0.0 else np.zeros(3)
        self._last_error = error
        out: FloatArray = self._inertia * (self._kp * error + self._kd * derivative) + self._integral
        return out


class Mixer:
    """Collective thrust (N) + body torque (N·m) → motor thrust fractions, keeping attitude authority first."""

    def __init__(self, params: QuadrotorParams) -> None:
        self._inverse = np.linalg.inv(params.allocation())
        self._max = params.max_thrust_per_motor_n

    def mix(self, collective_n: float, torque_nm: FloatArray) -> FloatArray:
        torque_only = self._inverse @ np.array([0.0, *torque_nm]) / self._max
        base = collective_n / (4.0 * self._max)
        # Shift the collective so the torque differential fits in [0, 1]; torque is scaled only if it cannot.
        span = torque_only.max() - torque_only.min()
        if span > 1.0:
            torque_only = torque_only / span
        base = clip_float(base, float(-torque_only.min()), float(1.0 - torque_only.max()))
        out: FloatArray = (base + torque_only).clip(0.0, 1.0)
        return out


def attitude_from_thrust_axis(z_axis: FloatArray, yaw: float) -> FloatArray:
    """R_I^V with body z along ``z_axis`` and heading ``yaw`` (rad about world z)."""
    z = z_axis / np.linalg.norm(z_axis)
    x_c = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    y = cross3(z, x_c)
    norm = np.linalg.norm(y)
    y = y / norm if norm > 1e-6 else np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    x = cross3(y, z)
    return np.column_stack([x, y, z])


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    attitude: FloatArray
    thrust_fraction: float  # collective, 0..1 of the maximum total thrust
    yaw_rate_rad_s: float = 0.0


class PositionController:
    """Guided-mode position/velocity loop of the emulated board → attitude + collective thrust."""

    def __init__(self, gains: FlightGains, params: QuadrotorParams, total_mass_kg: float) -> None:
        self._g = gains
        self._mass = total_mass_kg
        self._max_total = 4.0 * params.max_thrust_per_motor_n
        self._vel_integral = np.zeros(3)

    def reset(self) -> None:
        self._vel_integral[:] = 0.0

    def update(
        self,
        position: FloatArray,
        velocity: FloatArray,
        R: FloatArray,
        position_sp: FloatArray | None,
        velocity_sp: FloatArray | None,
        yaw_sp: float,
        dt: float,
    ) -> AttitudeSetpoint:
        g = self._g
        v_sp = np.zeros(3) if velocity_sp is None else np.array(velocity_sp, dtype=np.float64)
        if position_sp is not None:
            v_sp = v_sp + g.position_p * (np.asarray(position_sp) - position)
        speed = np.linalg.norm(v_sp)
        if speed > g.max_speed_m_s:
            v_sp *= g.max_speed_m_s / speed
        v_err = v_sp - velocity
        self._vel_integral = (self._vel_integral + v_err * dt).clip(-2.0, 2.0)
        accel = g.velocity_p * v_err + g.velocity_i * self._vel_integral + np.array([0.0, 0.0, GRAVITY])
        accel[2] = max(accel[2], 0.2 * GRAVITY)
        horizontal = np.linalg.norm(accel[:2])
        max_horizontal = accel[2] * np.tan(g.max_tilt_rad)
        if horizontal > max_horizontal:
            accel[:2] *= max_horizontal / horizontal
        R_sp = attitude_from_thrust_axis(accel, yaw_sp)
        collective = self._mass * float(accel @ R[:, 2])
        return AttitudeSetpoint(R_sp, clip_float(collective / self._max_total, 0.0, 1.0))
