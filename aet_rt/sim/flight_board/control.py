"""The emulated flight board's own controllers: position (guided), attitude (200 Hz), rate (500 Hz), mixer.

These are what the autopilot emulator runs on the emulated motors, standing in for PX4/ArduPilot firmware.
Attitudes are rotation matrices R_I^V in the world-z-up / body-FLU frames of :mod:`aet_rt.sim.quadrotor`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.mat3 import Vec3
from aet_rt.kinematics.numpy_twins import clip_float, cross3
from aet_rt.sim.quadrotor import GRAVITY, QuadrotorParams

FloatArray = NDArray[np.float64]


def as_vec3(v: FloatArray | Vec3) -> Vec3:
    """A 3-vector as a float triple (the scalar loops take these)."""
    a, b, c = v.tolist() if isinstance(v, np.ndarray) else (float(x) for x in v)
    return a, b, c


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
        self._kp = tuple(float(k) for k in gains.attitude_p)
        self._limit = tuple(float(v) for v in gains.max_rate_rad_s)

    def update(self, R: FloatArray, R_sp: FloatArray, yaw_rate_ff: float = 0.0) -> FloatArray:
        # The products stay numpy's (their sums); the rest is element-wise, so scalar gives the same bits.
        m = (R_sp.T @ R - R.T @ R_sp).ravel().tolist()
        (k0, k1, k2), (l0, l1, l2) = self._kp, self._limit
        rates = (-k0 * (0.5 * m[7]), -k1 * (0.5 * m[2]), -k2 * (0.5 * m[3]) + yaw_rate_ff)  # −kp·½·vee(·)
        return np.array((clip_float(rates[0], -l0, l0), clip_float(rates[1], -l1, l1), clip_float(rates[2], -l2, l2)))


class RateController:
    """Body-rate PID with integrator clamp, output as body torque (N·m) through the airframe inertia.

    Scalar per axis (it runs at 500 Hz): numpy's element-wise operations in the same order, so the same bits."""

    def __init__(self, gains: FlightGains, params: QuadrotorParams) -> None:
        self._kp, self._ki, self._kd = (tuple(float(v) for v in g) for g in (gains.rate_p, gains.rate_i, gains.rate_d))
        self._limit = float(gains.rate_integrator_limit_nm)
        self._inertia = tuple(float(v) for v in np.asarray(params.inertia_kg_m2, dtype=np.float64).reshape(3))
        self._integral = (0.0, 0.0, 0.0)  # the integrator's torque contribution, N·m
        self._last_error = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self._integral = (0.0, 0.0, 0.0)
        self._last_error = (0.0, 0.0, 0.0)

    def update(self, rates: FloatArray, rates_sp: FloatArray, dt: float, *, integrate: bool = True) -> FloatArray:
        return np.array(self.update_scalar(as_vec3(rates), as_vec3(rates_sp), dt, integrate=integrate))

    def update_scalar(self, rates: Vec3, rates_sp: Vec3, dt: float, *, integrate: bool = True) -> Vec3:
        """:meth:`update` on float triples."""
        (i0, i1, i2), (p0, p1, p2), (k0, k1, k2), (d0, d1, d2) = self._inertia, self._kp, self._ki, self._kd
        e0, e1, e2 = rates_sp[0] - rates[0], rates_sp[1] - rates[1], rates_sp[2] - rates[2]
        n0, n1, n2 = self._integral
        if integrate and dt > 0.0:
            lim = self._limit
            n0 = clip_float(n0 + i0 * k0 * e0 * dt, -lim, lim)
            n1 = clip_float(n1 + i1 * k1 * e1 * dt, -lim, lim)
            n2 = clip_float(n2 + i2 * k2 * e2 * dt, -lim, lim)
            self._integral = (n0, n1, n2)
        l0, l1, l2 = self._last_error
        if dt > 0.0:
            r0, r1, r2 = (e0 - l0) / dt, (e1 - l1) / dt, (e2 - l2) / dt
        else:
            r0 = r1 = r2 = 0.0
        self._last_error = (e0, e1, e2)
        return (i0 * (p0 * e0 + d0 * r0) + n0, i1 * (p1 * e1 + d1 * r1) + n1, i2 * (p2 * e2 + d2 * r2) + n2)


class Mixer:
    """Collective thrust (N) + body torque (N·m) → motor thrust fractions, keeping attitude authority first."""

    def __init__(self, params: QuadrotorParams) -> None:
        self._inverse = np.linalg.inv(params.allocation())
        self._max = params.max_thrust_per_motor_n

    def mix(self, collective_n: float, torque_nm: FloatArray | Vec3) -> FloatArray:
        t0, t1, t2 = as_vec3(torque_nm)
        torque_only = self._inverse @ np.array((0.0, t0, t1, t2)) / self._max  # numpy's sums, kept
        base = collective_n / (4.0 * self._max)
        # Shift the collective so the torque differential fits in [0, 1]; torque is scaled only if it cannot.
        # Scalar max/min give numpy's values except on NaN and on a zero extreme (whose sign numpy's reduction
        # picks by its own rules): those take numpy's path.
        t = torque_only.tolist()
        hi, lo = max(t), min(t)
        if hi - lo > 1.0:
            span = hi - lo
            t = [v / span for v in t]
            hi, lo = max(t), min(t)
        total = t[0] + t[1] + t[2] + t[3]  # NaN if any is (or inf − inf: numpy's path is right for that too)
        if not (total == total and hi != 0.0 and lo != 0.0):
            return self._mix_numpy(base, torque_only)
        shifted = clip_float(base, -lo, 1.0 - hi)
        out = [shifted + v for v in t]  # clipped to [0, 1] as numpy's clip does (−0.0 stays −0.0 there too)
        return np.array([0.0 if v < 0.0 else (1.0 if v > 1.0 else v) for v in out])

    @staticmethod
    def _mix_numpy(base: float, torque_only: FloatArray) -> FloatArray:
        """The general path (numpy's max, min and clip) for inputs with NaN or signed zeros."""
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
