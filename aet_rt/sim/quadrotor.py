"""Rigid-body quadrotor with first-order motors, drag, wind, ground contact and the arm's load on the body.

Frames (docs/arm-model.md#frames): world I with z up, body V with x forward, y left, z up (thrust along +z_V). The
flight-board emulator converts to MAVLink's NED/FRD at its edge. Seeded and deterministic: the only randomness
is the wind gust generator, drawn from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.mat3 import exp_rotation, mat_mul
from aet_rt.kinematics.so3 import skew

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


_AT_REST = np.array([0.0, 0.0, GRAVITY])  # the specific force of an airframe at rest (only ever copied)

# An ArmLoad's numbers as plain floats: (mass_kg, com_m, com_accel_m_s2).
ArmLoadScalars = tuple[float, tuple[float, float, float], tuple[float, float, float]]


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
    """Integrates the airframe with a fixed step; motor commands are thrust fractions in [0, 1].

    The state stays numpy arrays (what readers and tests use); the step itself is scalar float arithmetic, as
    numpy's per-call overhead on 3-vectors dominates the arithmetic (tools/bench/sim_physics.py measures the step).
    """

    def __init__(self, params: QuadrotorParams | None = None, *, ground_z_m: float = 0.0) -> None:
        self.params = params or QuadrotorParams()
        self.state = QuadrotorState()
        self.ground_z_m = ground_z_m
        self._alloc = self.params.allocation()
        self._alloc_rows: list[list[float]] = self._alloc.tolist()
        self._inertia = np.array(self.params.inertia_kg_m2)
        self.wind_m_s = np.zeros(3)
        self._blend_dt = -1.0
        self._blend = 0.0

    @property
    def allocation_matrix(self) -> FloatArray:
        return self._alloc

    def step(self, dt: float, motor_commands: FloatArray, arm: ArmLoad | None = None) -> None:
        """Advance by ``dt`` seconds with motor commands (4,) in [0, 1] (thrust fraction of the maximum)."""
        load: ArmLoadScalars | None = None
        if arm is not None:
            cx, cy, cz = np.asarray(arm.com_m, dtype=np.float64).tolist()
            ax, ay, az = np.asarray(arm.com_accel_m_s2, dtype=np.float64).tolist()
            load = (arm.mass_kg, (cx, cy, cz), (ax, ay, az))
        self.step_loaded(dt, motor_commands, load)

    def step_loaded(self, dt: float, motor_commands: FloatArray, load: ArmLoadScalars | None) -> None:
        """:meth:`step` with the arm's load as plain floats (mass, COM, COM acceleration): the World's 1 kHz path,
        where an ArmLoad's arrays cost more to make and read back than the load's arithmetic."""
        p, s = self.params, self.state
        if dt != self._blend_dt:
            self._blend_dt, self._blend = dt, 1.0 - math.exp(-dt / p.motor_time_constant_s)
        blend, t_max = self._blend, p.max_thrust_per_motor_n
        thrust = [
            # NaN → 0, then clip to [0, 1] (min/max written as the comparisons they make: calls cost more)
            t + (((c if c < 1.0 else 1.0) if c > 0.0 else 0.0) * t_max - t) * blend
            for t, c in zip(
                s.motor_thrust_n.tolist(), np.asarray(motor_commands, dtype=np.float64).ravel().tolist(), strict=True
            )
        ]
        t0, t1, t2, t3 = thrust
        a_f, a_x, a_y, a_z = self._alloc_rows
        collective = a_f[0] * t0 + a_f[1] * t1 + a_f[2] * t2 + a_f[3] * t3
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = s.attitude.ravel().tolist()
        wx, wy, wz = s.rates_rad_s.tolist()
        kw = p.angular_drag_nm_per_rad_s
        tx = a_x[0] * t0 + a_x[1] * t1 + a_x[2] * t2 + a_x[3] * t3 - kw * wx
        ty = a_y[0] * t0 + a_y[1] * t1 + a_y[2] * t2 + a_y[3] * t3 - kw * wy
        tz = a_z[0] * t0 + a_z[1] * t1 + a_z[2] * t2 + a_z[3] * t3 - kw * wz
        vx, vy, vz = s.velocity_m_s.tolist()
        ux, uy, uz = self.wind_m_s.tolist()
        kv = p.linear_drag_n_per_m_s
        fx = r2 * collective - kv * (vx - ux)
        fy = r5 * collective - kv * (vy - uy)
        fz = r8 * collective - kv * (vz - uz)
        mass = p.mass_kg
        if load is not None:
            m, (cx, cy, cz), (ax, ay, az) = load
            mass += m
            mg = m * GRAVITY
            # arm gravity R^T (0, 0, −mg) plus the reaction −m·a of the arm's COM, both in the body frame
            qx, qy, qz = -m * ax, -m * ay, -m * az
            gx, gy, gz = qx - mg * r6, qy - mg * r7, qz - mg * r8
            tx += cy * gz - cz * gy
            ty += cz * gx - cx * gz
            tz += cx * gy - cy * gx
            fx += r0 * qx + r1 * qy + r2 * qz
            fy += r3 * qx + r4 * qy + r5 * qz
            fz += r6 * qx + r7 * qy + r8 * qz
        # specific force: R^T (accel + g) = R^T f / m
        sx, sy, sz = fx / mass, fy / mass, fz / mass
        accel_z = sz - GRAVITY
        ix, iy, iz = p.inertia_kg_m2
        # Euler: ω̇ = (τ − ω × Iω) / I
        wx, wy, wz = (
            wx + (tx - (wy * iz * wz - wz * iy * wy)) / ix * dt,
            wy + (ty - (wz * ix * wx - wx * iz * wz)) / iy * dt,
            wz + (tz - (wx * iy * wy - wy * ix * wx)) / iz * dt,
        )
        R = mat_mul((r0, r1, r2, r3, r4, r5, r6, r7, r8), exp_rotation(wx * dt, wy * dt, wz * dt))
        vx, vy, vz = vx + sx * dt, vy + sy * dt, vz + accel_z * dt
        px, py, pz = s.position_m.tolist()
        px, py, pz = px + vx * dt, py + vy * dt, pz + vz * dt
        s.motor_thrust_n = np.array(thrust)
        # The state's arrays are built once, after the ground contact (scalar too): each array costs more than
        # the arithmetic of its three numbers.
        if pz > self.ground_z_m:
            s.on_ground = False
            s.specific_force_m_s2 = np.array(
                [r0 * sx + r3 * sy + r6 * sz, r1 * sx + r4 * sy + r7 * sz, r2 * sx + r5 * sy + r8 * sz]
            )
            s.rates_rad_s = np.array([wx, wy, wz])
            s.attitude = np.array(R).reshape(3, 3)
            s.velocity_m_s = np.array([vx, vy, vz])
            s.position_m = np.array([px, py, pz])
            return
        # Resting on the ground: no penetration, no sliding, the ground reaction levels the airframe.
        s.position_m = np.array([px, py, self.ground_z_m])
        s.velocity_m_s = np.array([0.0, 0.0, 0.0 if vz < 0.0 else vz])
        s.rates_rad_s = np.zeros(3)
        s.attitude = _level(R[0], R[3])
        s.on_ground = True
        s.specific_force_m_s2 = _AT_REST.copy()  # a fresh array per state (copying one costs less than making it)

    def _ground_contact(self) -> None:
        """The ground's reaction on the present state (what :meth:`step` applies, scalar, to its result)."""
        s = self.state
        if s.position_m[2] > self.ground_z_m:
            s.on_ground = False
            return
        s.position_m[2] = self.ground_z_m
        if s.velocity_m_s[2] < 0.0:
            s.velocity_m_s = np.zeros(3)
        s.velocity_m_s[:2] = 0.0
        s.rates_rad_s = np.zeros(3)
        r = s.attitude.ravel().tolist()
        s.attitude = _level(r[0], r[3])
        s.on_ground = True
        s.specific_force_m_s2 = np.array([0.0, 0.0, GRAVITY])


def _level(r00: float, r10: float) -> FloatArray:
    """The attitude with its heading kept and the rest levelled: exp([(0, 0, yaw)]×) = Rz(yaw) in closed form."""
    norm = math.hypot(r00, r10)
    c, sn = (r00 / norm, r10 / norm) if norm > 0.0 else (1.0, 0.0)
    return np.array((c, -sn, 0.0, sn, c, 0.0, 0.0, 0.0, 1.0)).reshape(3, 3)  # flat, then shaped: cheaper


def body_rate_matrix(w: FloatArray) -> FloatArray:
    """[ω]× — exposed for emulators that integrate attitude themselves."""
    return skew(np.asarray(w, dtype=np.float64))
