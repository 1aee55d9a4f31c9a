"""The physics of the whole vehicle, stepped with a fixed dt by one owner: airframe, arm, reel servos, end disks.

* Six :class:`ServoMotor` shafts (keyed by servo id) drive the reels: D_j = direction_j · r_reel · θ_j, in the
  logs' order (section 1 axis r, section 1 axis p, section 2 r, …). The emulators write the motors' registers;
  the world steps them with the tendon load.
* The arm (:class:`ArmPhysics`) follows D. The world passes D through the vehicle's calibrated motor map
  (:class:`ArmModel`), so the shape the physics makes is the shape the runtime's own map reads back from D; the
  reel loads come back through the transpose of the same linear map (virtual work).
* The arm's centre of mass (ArmModel.com, in V via T_V^B) and its acceleration (second difference) load the
  quadrotor each step (:class:`ArmLoad`).
* End-disk truth for the IMUs: R_I^{IMU_i} = R_I^V · R_V^B · R_B^{S_i} · mount_i, body rates from consecutive
  rotations, specific force from the second difference of each disk's world position.

The airframe runs at ``physics_hz`` (config ``sim.physics_hz``); the arm, its servos, the COM load and the
end-disk truth at ``arm_hz`` (an integer divider, after the airframe step, so the truth is current at each arm
step). ``bench = True`` holds the airframe still (a stand, as in the authors' bench logs). Autopilot emulators
use ``set_rotor_commands``, ``quad.state`` and ``time_s``; ``start_hovering`` starts level in the air.

Seeded and deterministic: every random draw comes from a generator derived from the seed and a stable name.
"""

from __future__ import annotations

import asyncio
import math
import zlib
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from aet_rt.config.devices import MotorAxis, ServoSpec
from aet_rt.config.model import AetConfig
from aet_rt.kinematics.attitude import mount_rotation
from aet_rt.kinematics.fast import IDENTITY, Mat3, _coeffs, _mul, _mv
from aet_rt.kinematics.model import ArmGeometry, ArmModel
from aet_rt.kinematics.shape import ArmShape
from aet_rt.sim.arm_physics import ArmPhysics, ArmPhysicsOutput, ArmPhysicsParams
from aet_rt.sim.quadrotor import GRAVITY, ArmLoad, Quadrotor, QuadrotorParams
from aet_rt.sim.servo_motor import ServoMotor

FloatArray = NDArray[np.float64]
MM = 1e-3
DEFAULT_PHYSICS_HZ = 2000.0
DEFAULT_ARM_HZ = 500.0
MAX_CATCH_UP_STEPS = 200


def motor_index(spec: ServoSpec) -> int:
    """Column of a servo in D (logs' order): two per section, axis r first."""
    return 2 * (spec.section - 1) + (0 if spec.axis is MotorAxis.R else 1)


def _vee_skew(M: FloatArray) -> FloatArray:
    """vee of the antisymmetric part, batched over (..., 3, 3): the small-angle log of a rotation."""
    out: FloatArray = 0.5 * np.stack(
        [M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], axis=-1
    )
    return out


@dataclass(frozen=True, slots=True)
class EndDiskTruth:
    """What the three end-disk IMUs would sense at one instant, in each IMU's own frame (index = disk − 1)."""

    time_s: float
    rotation: FloatArray  # (3, 3, 3) R_I^{IMU_i}
    rate_rad_s: FloatArray  # (3, 3)
    specific_force_m_s2: FloatArray  # (3, 3)
    position_m: FloatArray  # (3, 3) in the world


@dataclass(slots=True)
class WindModel:
    """Mean wind plus a first-order (Ornstein-Uhlenbeck) gust per axis, drawn from a seeded generator."""

    mean_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    gust_std_m_s: float = 0.0
    gust_time_constant_s: float = 2.0
    gust_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))

    def step(self, dt: float, rng: np.random.Generator) -> FloatArray:
        if self.gust_std_m_s > 0.0:
            a = math.exp(-dt / self.gust_time_constant_s)
            self.gust_m_s = a * self.gust_m_s + self.gust_std_m_s * math.sqrt(1.0 - a * a) * rng.standard_normal(3)
        out: FloatArray = self.mean_m_s + self.gust_m_s
        return out


def quadrotor_params(cfg: AetConfig, arm_mass_kg: float) -> QuadrotorParams:
    uav = cfg.vehicle.uav
    return QuadrotorParams(
        mass_kg=uav.mass_kg - arm_mass_kg,
        inertia_kg_m2=uav.inertia_kg_m2,
        arm_length_m=uav.arm_length_m,
        max_thrust_per_motor_n=uav.max_thrust_per_rotor_n(GRAVITY),
        torque_per_thrust_m=uav.torque_per_thrust_m,
        motor_time_constant_s=uav.motor_time_constant_s,
        # the airframe model has one linear drag coefficient: the mean of the configured axes
        linear_drag_n_per_m_s=float(np.mean(uav.linear_drag_n_s_m)),
    )


def arm_params(cfg: AetConfig) -> ArmPhysicsParams:
    v = cfg.vehicle
    return ArmPhysicsParams(
        section_length_m=tuple(s.length_m for s in v.arm.sections),  # type: ignore[arg-type]
        tendon_radius_m=tuple(s.tendon_radius_m for s in v.arm.sections),  # type: ignore[arg-type]
        reel_radius_m=v.motors.reel_radius_m,
    )


class World:
    """The vehicle's physics. ``step()`` advances it by ``dt``; one owner calls it (see :func:`run_world`)."""

    def __init__(
        self,
        cfg: AetConfig,
        *,
        seed: int | None = None,
        physics_hz: float | None = None,
        arm_hz: float = DEFAULT_ARM_HZ,
    ) -> None:
        sim = cfg.sim if cfg.sim is not None else cfg.hil
        self.seed = int(seed if seed is not None else (sim.seed if sim is not None else 0))
        hz = physics_hz if physics_hz is not None else (sim.physics_hz if sim is not None else DEFAULT_PHYSICS_HZ)
        self.dt = 1.0 / float(hz)
        # The arm (3 Hz bandwidth), its servos and the end-disk truth run on an integer divider of the airframe
        # rate: they cost most of a step and gain nothing from 2 kHz.
        self.arm_divider = max(1, round(float(hz) / arm_hz))
        self.arm_dt = self.dt * self.arm_divider
        self.time_s = 0.0
        self.steps = 0
        self.skipped_steps = 0
        self.model = ArmModel.from_config(cfg)
        self.arm = ArmPhysics(arm_params(cfg))
        self.quad = Quadrotor(quadrotor_params(cfg, self.model.mass_kg))
        self.wind = WindModel()
        self._wind_rng = self.rng("wind")
        self.reel_radius_m = cfg.vehicle.motors.reel_radius_m
        if cfg.devices is None:
            raise ValueError("the World needs the config's devices section (servo ids, sections, directions)")
        servos = cfg.devices.servo_bus.servos
        self.servo_specs: dict[int, ServoSpec] = {s.id: s for s in servos}
        self.motors: dict[int, ServoMotor] = {s.id: ServoMotor() for s in servos}
        self._index = np.array([motor_index(s) for s in servos])
        self._direction = np.array([float(s.direction) for s in servos])
        self._ids = [s.id for s in servos]
        self._map_a, self._map_b = self._ideal_map()
        self.rotor_commands = np.zeros(4)
        self.bench = False  # True: the airframe is held on a stand (the authors' bench tests): only the arm moves
        self.reel_torque_nm: dict[int, float] = {i: 0.0 for i in self._ids}
        self.arm_output: ArmPhysicsOutput | None = None
        self._disk_R_b, self._disk_p_b, com_b = arm_frames(self.arm.shape.w, self.model.geometry)
        self.arm_load = ArmLoad(self.model.mass_kg, self._to_v(com_b), np.zeros(3))
        self._com_hist: list[FloatArray] = [self.arm_load.com_m] * 2
        self._disk_hist: list[tuple[FloatArray, FloatArray]] = []
        self._mounts = np.stack([mount_rotation(sec.imu_mount) for sec in self.model.calibration.sections])
        self.end_disks = self._end_disk_truth()

    # -- set-up and inputs -------------------------------------------------------------------------------------
    def rng(self, name: str) -> np.random.Generator:
        """A generator for one consumer, derived from the world seed and a stable name (not Python's hash)."""
        return np.random.default_rng(np.random.SeedSequence([self.seed, zlib.crc32(name.encode())]))

    def set_rotor_commands(self, cmd4: FloatArray) -> None:
        """Thrust fractions (4,) in [0, 1] for the rotors (front-left, back-right, front-right, back-left)."""
        cmd = np.asarray(cmd4, dtype=np.float64).reshape(4)
        self.rotor_commands = np.clip(np.nan_to_num(cmd), 0.0, 1.0)

    @property
    def hover_command(self) -> float:
        """Per-rotor command that carries the whole vehicle level."""
        p = self.quad.params
        return (p.mass_kg + self.model.mass_kg) * GRAVITY / (4.0 * p.max_thrust_per_motor_n)

    def start_hovering(self, altitude_m: float) -> None:
        """Put the vehicle in the air, level, rotors already at hover thrust (no spin-up transient)."""
        s = self.quad.state
        s.position_m = np.array([0.0, 0.0, float(altitude_m)])
        s.on_ground = False
        hover = self.hover_command
        s.motor_thrust_n = np.full(4, hover * self.quad.params.max_thrust_per_motor_n)
        self.set_rotor_commands(np.full(4, hover))
        self._disk_hist.clear()
        self.end_disks = self._end_disk_truth()

    # -- state -------------------------------------------------------------------------------------------------
    @property
    def shape(self) -> ArmShape:
        return self.arm.shape

    def reel_displacements_m(self) -> FloatArray:
        """D (6,) in metres, logs' order and sign, from the six shafts."""
        d = np.zeros(6)
        angles = np.array([self.motors[i].shaft_angle_rad for i in self._ids])
        d[self._index] = self._direction * self.reel_radius_m * angles
        return d

    @property
    def R_IB(self) -> FloatArray:
        out: FloatArray = self.quad.state.attitude @ self.model.T_VB[:3, :3]
        return out

    # -- stepping ----------------------------------------------------------------------------------------------
    def step(self) -> None:
        dt = self.dt
        self.quad.wind_m_s = self.wind.step(dt, self._wind_rng)
        if not self.bench:
            self.quad.step(dt, self.rotor_commands, self.arm_load)
        self.time_s += dt
        self.steps += 1
        if self.steps % self.arm_divider == 0:
            self._arm_step()  # after the airframe: the end-disk truth is current at every arm step

    def _arm_step(self) -> None:
        dt = self.arm_dt
        g_base = self.R_IB.T @ np.array([0.0, 0.0, -1.0])
        out = self.arm.step(dt, self._ideal_d(self.reel_displacements_m()), g_base)
        self.arm_output = out
        torque_d = self._map_a.T @ out.reel_torque_nm
        for k, servo_id in enumerate(self._ids):
            shaft = float(self._direction[k] * torque_d[self._index[k]])
            self.reel_torque_nm[servo_id] = shaft
            self.motors[servo_id].step(dt, shaft)
        self._disk_R_b, self._disk_p_b, com_b = arm_frames(out.shape.w, self.model.geometry)
        self.arm_load = self._arm_load(self._to_v(com_b))
        self.end_disks = self._end_disk_truth()

    def advance(self, seconds: float) -> None:
        """Step ``round(seconds / dt)`` times (tests and offline runs)."""
        for _ in range(round(seconds / self.dt)):
            self.step()

    # -- internals ---------------------------------------------------------------------------------------------
    def _ideal_map(self) -> tuple[FloatArray, FloatArray]:
        """D_ideal = A·D + b: the reel displacements the eq.-(3) physics needs to make the calibrated map's shape."""
        def ideal(d_m: FloatArray) -> FloatArray:
            w = self.model.shape_from_motors(d_m / MM).w
            out: FloatArray = self.arm.motors_from_w(w)
            return out

        b = ideal(np.zeros(6))
        a = np.column_stack([ideal(np.eye(6)[j]) - b for j in range(6)])
        return a, b

    def _ideal_d(self, d_m: FloatArray) -> FloatArray:
        out: FloatArray = self._map_a @ d_m + self._map_b
        return out

    def _to_v(self, x_b: FloatArray) -> FloatArray:
        T = self.model.T_VB
        out: FloatArray = x_b @ T[:3, :3].T + T[:3, 3]
        return out

    def _arm_load(self, c: FloatArray) -> ArmLoad:
        prev, prev2 = self._com_hist
        accel = (c - 2.0 * prev + prev2) / (self.arm_dt * self.arm_dt)
        self._com_hist = [c, prev]
        return ArmLoad(self.model.mass_kg, c, accel)

    def _end_disk_truth(self) -> EndDiskTruth:
        s = self.quad.state
        R_IB = self.R_IB
        R = R_IB @ self._disk_R_b @ self._mounts
        disks_v = self._to_v(self._disk_p_b)
        p = s.position_m + disks_v @ s.attitude.T
        hist = self._disk_hist
        if not hist:
            hist[:] = [(R, p), (R, p)]
        (R1, p1), (_, p2) = hist
        dt = self.arm_dt
        rate = _vee_skew(np.swapaxes(R1, -1, -2) @ R) / dt
        accel = (p - 2.0 * p1 + p2) / (dt * dt)
        f_world = accel + np.array([0.0, 0.0, GRAVITY])
        f_imu = np.einsum("ikj,ik->ij", R, f_world)
        hist[:] = [(R, p), (R1, p1)]
        return EndDiskTruth(self.time_s, R, rate, f_imu, p)


def arm_frames(w: FloatArray, g: ArmGeometry) -> tuple[FloatArray, FloatArray, FloatArray]:
    """End-disk rotations R_B^{S_i} (3, 3, 3), positions (3, 3) and the arm's COM (3,) in B, in plain floats.

    The same model as ArmModel.disk_poses / ArmModel.com (the tests compare them); numpy's per-call overhead on
    3×3 algebra cost most of a physics step, scalar arithmetic is several times faster.
    """
    R: Mat3 = IDENTITY
    px = py = pz = 0.0
    rotations: list[Mat3] = []
    positions: list[tuple[float, float, float]] = []
    mx = my = mz = 0.0
    for i in range(3):
        wx, wy = float(w[i, 0]), float(w[i, 1])
        a2, A, B, C, _, _ = _coeffs(wx, wy)
        L = float(g.lengths_m[i])
        cx, cy, cz = _mv(R, L * C * wy, -L * C * wx, L * B)  # arc centroid: (1 − A)/a² = C
        m_arc = float(g.section_mass_kg[i])
        mx, my, mz = mx + m_arc * (px + cx), my + m_arc * (py + cy), mz + m_arc * (pz + cz)
        dx, dy, dz = _mv(R, L * B * wy, -L * B * wx, L * A)
        px, py, pz = px + dx, py + dy, pz + dz
        bxy = B * wx * wy
        R = _mul(R, (1.0 - B * wy * wy, bxy, A * wy, bxy, 1.0 - B * wx * wx, -A * wx, -A * wy, A * wx, 1.0 - B * a2))
        m_disk = float(g.disk_mass_kg[i])
        mx, my, mz = mx + m_disk * px, my + m_disk * py, mz + m_disk * pz
        rotations.append(R)
        positions.append((px, py, pz))
    tx, ty, tz = _mv(R, float(g.tool_m[0]), float(g.tool_m[1]), float(g.tool_m[2]))
    m_tool = g.tool_mass_kg
    mx, my, mz = mx + m_tool * (px + tx), my + m_tool * (py + ty), mz + m_tool * (pz + tz)
    total = float(g.section_mass_kg.sum() + g.disk_mass_kg.sum()) + m_tool
    return (
        np.array(rotations).reshape(3, 3, 3),
        np.array(positions),
        np.array([mx / total, my / total, mz / total]),
    )


async def run_world(world: World, rate_hz: float | None = None) -> None:
    """Step ``world`` on absolute deadlines of the running loop (virtual or real time), forever.

    Each wake-up (every 1/``rate_hz`` s, default the physics rate) steps the world until its time has caught up
    with the loop's; after a stall, at most :data:`MAX_CATCH_UP_STEPS` steps are run and the rest are skipped
    (counted in ``world.skipped_steps``) so a late loop never spirals.
    """
    loop = asyncio.get_running_loop()
    period = world.dt if rate_hz is None else 1.0 / rate_hz
    start = loop.time()
    done = skipped = 0
    k = 0
    while True:
        k += 1
        await _sleep_until(loop, start + k * period)
        due = int((loop.time() - start) / world.dt + 1e-6) - done - skipped
        if due > MAX_CATCH_UP_STEPS:
            skipped += due - MAX_CATCH_UP_STEPS
            world.skipped_steps += due - MAX_CATCH_UP_STEPS
            due = MAX_CATCH_UP_STEPS
        for _ in range(due):
            world.step()
        done += due


def _wake(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)


async def _sleep_until(loop: asyncio.AbstractEventLoop, deadline: float) -> None:
    fut: asyncio.Future[None] = loop.create_future()
    handle = loop.call_at(deadline, _wake, fut)
    try:
        await fut
    finally:
        handle.cancel()
