"""Direct-call co-simulation shared by the paper's experiments (no byte layer).

The World (airframe + arm physics + reel servos) is stepped in-process with its fixed physics step. Around it
run the real controllers at their rates, called directly instead of through the emulated devices' bytes:

* the emulated flight board's own loops (aet_rt.sim.flight_board.control): attitude 200 Hz, rate 500 Hz, mixer;
* our UavPositionController (+ HoverThrustEstimator) at 100 Hz, optionally with the arm feed-forward;
* the arm cascade (aet_rt.control.arm_cascade): configuration 100 Hz, tension 200 Hz, speed 500 Hz, writing the
  World's servo motors' goal speeds (speed mode) and reading their quantised encoders and load readings.

State feedback for the UAV loop is the simulator's truth (no EKF, no odometry latency): these experiments test
the controllers, planners and models, not the estimators.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aet_rt.app.loops import cascade_gains, uav_gains
from aet_rt.config import AetConfig, load_config
from aet_rt.control.arm_cascade import ConfigurationController, MotorLimits, SpeedLoop, TensionLoop
from aet_rt.control.uav import (
    ArmFeedForward,
    AttitudeCommand,
    HoverThrustEstimator,
    UavPositionController,
    UavReference,
)
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.sim.flight_board.control import AttitudeController, FlightGains, Mixer, RateController
from aet_rt.sim.quadrotor import GRAVITY
from aet_rt.sim.servo_bus.motor import STALL_TORQUE_NM, STEPS_PER_REV, MotorMode
from aet_rt.sim.world import World, motor_index
from tests.external import authors_dir

FloatArray = NDArray[np.float64]
ARCHITECTURE = "co-simulation, no byte layer"
ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = ROOT / "configs" / "sim.yaml"
AUTHORS = authors_dir()  # the authors' logs: AET_AUTHORS_DATA, else ../shared/data/authors (tests/external.py)
RAD_PER_STEP = 2.0 * math.pi / STEPS_PER_REV
PHYSICS_HZ = 1000.0  # the airframe step dominates the cost; 1 kHz keeps the 500 Hz rate loop on whole steps


def quat_to_matrix(q: FloatArray) -> FloatArray:
    w, x, y, z = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def roll_pitch_deg(R: FloatArray) -> tuple[float, float]:
    """ZYX roll and pitch of R_I^V in degrees."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
    return math.degrees(roll), math.degrees(pitch)


class FlightBoard:
    """The emulated board's attitude (200 Hz) and rate (500 Hz) loops and mixer, on the World's airframe."""

    def __init__(self, world: World, *, accept_torque_ff: bool = False) -> None:
        p = world.quad.params
        gains = FlightGains()
        self.world = world
        self.attitude = AttitudeController(gains)
        self.rate = RateController(gains, p)
        self.mixer = Mixer(p)
        self.max_total_n = 4.0 * p.max_thrust_per_motor_n
        self.accept_torque_ff = accept_torque_ff
        self.target: AttitudeCommand | None = None
        self.rates_sp = np.zeros(3)

    def attitude_step(self) -> None:
        if self.target is not None:
            R_sp = quat_to_matrix(self.target.quaternion_wxyz)
            self.rates_sp = self.attitude.update(self.world.quad.state.attitude, R_sp)

    def rate_step(self, dt: float) -> None:
        if self.target is None:
            return
        s = self.world.quad.state
        torque = self.rate.update(s.rates_rad_s, self.rates_sp, dt)
        if self.accept_torque_ff:
            torque = torque + self.target.torque_ff_nm
        self.world.set_rotor_commands(self.mixer.mix(self.target.thrust * self.max_total_n, torque))


class ArmDrive:
    """The arm cascade on the World's six servo motors, in motor order (logs' order)."""

    def __init__(self, cfg: AetConfig, world: World) -> None:
        self.world = world
        model = world.model
        sections = cfg.vehicle.arm.sections
        limits = MotorLimits(travel_m=cfg.vehicle.motors.travel_limit_m,
                             alpha_max_rad=tuple(s.alpha_max_rad for s in sections),  # type: ignore[arg-type]
                             speed_m_s=cfg.control.arm.motor_speed_limit_m_s)
        self.configuration = ConfigurationController(lambda s: model.motors_from_shape(s) * 1e-3, limits)
        gains = cascade_gains(cfg)
        self.tension = TensionLoop(gains)
        self.speed = SpeedLoop(gains)
        self.reel_radius_m = cfg.vehicle.motors.reel_radius_m
        order = sorted(world.servo_specs.values(), key=motor_index)
        self.motors = [world.motors[s.id] for s in order]
        self.direction = np.array([float(s.direction) for s in order])
        for m in self.motors:
            m.regs.mode = MotorMode.SPEED
            m.regs.goal_speed = 0
        self.desired_shape = ArmConfiguration(np.zeros((3, 2)))
        self.d_desired_m: FloatArray | None = None  # set directly to bypass the configuration loop
        self.torque_sp = np.zeros(6)
        self._d_d = np.zeros(6)

    def encoder_d_m(self) -> FloatArray:
        """D (m) from the encoders as the servos report them (whole steps)."""
        steps = np.array([round(m.state.position_steps) - 2048 for m in self.motors], dtype=np.float64)
        out: FloatArray = self.direction * self.reel_radius_m * RAD_PER_STEP * steps
        return out

    def measured_torque_nm(self) -> FloatArray:
        load = np.array([round(m.state.load_permille) / 1000.0 for m in self.motors])
        out: FloatArray = load * self.direction * STALL_TORQUE_NM
        return out

    def configuration_step(self) -> None:
        if self.d_desired_m is not None:
            self._d_d = self.d_desired_m
        else:
            self._d_d, _ = self.configuration.update(self.desired_shape, 1.0 / 100.0)

    def tension_step(self, dt: float) -> None:
        # dt as the runtime's tension task passes it: without it the loop's length integral is off (P-only droop)
        self.torque_sp = self.tension.update(self._d_d, self.encoder_d_m(), dt).torque_sp_nm

    def speed_step(self, dt: float) -> None:
        v = self.speed.update(self.torque_sp, self.measured_torque_nm(), np.zeros(6, dtype=bool), dt)
        reel = v / self.reel_radius_m
        for m, k, r in zip(self.motors, self.direction, reel, strict=True):
            m.regs.goal_speed = round(k * r / RAD_PER_STEP)

    @property
    def d_desired(self) -> FloatArray:
        return self._d_d.copy()


@dataclass
class Recorder:
    rows: dict[str, list[Any]] = field(default_factory=dict)

    def add(self, **values: Any) -> None:
        for k, v in values.items():
            self.rows.setdefault(k, []).append(v)

    def array(self, key: str) -> FloatArray:
        return np.asarray(self.rows[key], dtype=np.float64)


class CoSim:
    """One run: the World, the flight board, the UAV position loop and the arm cascade on a 2 kHz master step."""

    def __init__(self, cfg: AetConfig | None = None, *, seed: int = 1, altitude_m: float = 1.5,
                 torque_ff: bool = False) -> None:
        self.cfg = cfg if cfg is not None else load_config(DEFAULT_CONFIG)
        self.world = World(self.cfg, seed=seed, physics_hz=PHYSICS_HZ)
        self.world.start_hovering(altitude_m)
        self.board = FlightBoard(self.world, accept_torque_ff=torque_ff)
        self.hover = HoverThrustEstimator(initial=self.cfg.control.uav.hover_thrust)
        self.uav = UavPositionController(uav_gains(self.cfg), self.hover)
        self.arm = ArmDrive(self.cfg, self.world)
        self.total_mass_kg = self.cfg.vehicle.uav.mass_kg
        self.hold = np.array([0.0, 0.0, altitude_m])
        self.uav_setpoint: Callable[[float], UavReference] = lambda t: UavReference(self.hold, np.zeros(3), np.zeros(3))
        self.arm_feed_forward: Callable[[float], ArmFeedForward | None] = lambda t: None
        self.arm_setpoint: Callable[[float], None] = lambda t: None  # sets arm.desired_shape or arm.d_desired_m
        self.on_tick: Callable[[CoSim], None] = lambda sim: None  # called at 100 Hz after the loops
        self.sp = self.uav_setpoint(0.0)
        self._prev_v = np.zeros(3)

    @property
    def t(self) -> float:
        return self.world.time_s

    def _position_step(self, dt: float) -> None:
        s = self.world.quad.state
        accel_z = (s.velocity_m_s[2] - self._prev_v[2]) / dt
        self._prev_v = s.velocity_m_s.copy()
        if self.board.target is not None:
            self.hover.update(self.board.target.thrust, accel_z, float(s.attitude[2, 2]))
        self.sp = self.uav_setpoint(self.t)
        self.board.target = self.uav.update(s.position_m, s.velocity_m_s, s.attitude, self.sp, dt,
                                            self.arm_feed_forward(self.t), self.total_mass_kg)

    def run(self, seconds: float) -> None:
        """Advance ``seconds``: 1 kHz physics; 500 Hz rate + speed loops; 200 Hz attitude + tension; 100 Hz rest."""
        n = round(seconds * PHYSICS_HZ)
        start = self.world.steps
        d100, d200, d500 = (round(PHYSICS_HZ / hz) for hz in (100.0, 200.0, 500.0))
        for k in range(start, start + n):
            if k % d100 == 0:
                self.arm_setpoint(self.t)
                self.arm.configuration_step()
                self._position_step(1.0 / 100.0)
            if k % d200 == 0:
                self.board.attitude_step()
                self.arm.tension_step(1.0 / 200.0)
            if k % d500 == 0:
                self.board.rate_step(1.0 / 500.0)
                self.arm.speed_step(1.0 / 500.0)
            self.world.step()
            if k % d100 == d100 - 1:
                self.on_tick(self)


def measured_arm_feed_forward(sim: CoSim) -> ArmFeedForward:
    """The arm's gravity moment (body axes) from the shape the encoders read back; no acceleration term."""
    model = sim.world.model
    R = sim.world.quad.state.attitude
    shape = model.shape_from_motors(sim.arm.encoder_d_m() * 1e3)
    tau_body = R.T @ np.asarray(model.com_moment(shape, R))
    return ArmFeedForward(model.mass_kg, np.zeros(3), tau_body)


# -- outputs ---------------------------------------------------------------------------------------------------
def finite(x: object) -> bool:
    if isinstance(x, dict):
        return all(finite(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return all(finite(v) for v in x)
    if isinstance(x, float):
        return math.isfinite(x)
    return True


def finish(name: str, out_dir: Path, metrics: dict[str, Any], fig: Any, ok: bool) -> int:
    """Write <name>.json and <name>.png, print the JSON, return the exit code (1 if the goal is missed)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = {"experiment": name, "architecture": ARCHITECTURE, **metrics, "goal_met": bool(ok)}
    text = json.dumps(metrics, indent=2, default=float)
    (out_dir / f"{name}.json").write_text(text + "\n")
    fig.savefig(out_dir / f"{name}.png", dpi=110)
    print(text)
    sys.stdout.flush()
    return 0 if ok else 1


def pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def rmse(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


GRAVITY_M_S2 = GRAVITY
