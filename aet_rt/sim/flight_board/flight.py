"""The emulated board's flight logic: arming, modes, offboard rules and failsafe, and its control cascade.

Guidance and attitude run at 200 Hz, the rate loop and the mixer at 500 Hz, on a 1 kHz master tick the
autopilot task drives. Everything here is in the sim's frames (world ENU z up, body FLU); NED lives at the edge.
"""

from __future__ import annotations

import enum
import itertools
import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from aet_rt.sim.flight_board.ardupilot import GUID_OPTION_THRUST, PX4_TO_ARDUPILOT, ardupilot_value, climb_rate
from aet_rt.sim.flight_board.battery import BatteryModel
from aet_rt.sim.flight_board.control import (
    AttitudeController,
    AttitudeSetpoint,
    FlightGains,
    Mixer,
    PositionController,
    RateController,
    as_vec3,
    attitude_from_thrust_axis,
)
from aet_rt.sim.flight_board.modes import BoardMode, Flavour
from aet_rt.sim.flight_board.params import ParamStore
from aet_rt.sim.flight_board.setpoints import OffboardAttitudeTarget, PositionTarget, Setpoint
from aet_rt.sim.ned import FloatArray
from aet_rt.sim.quadrotor import GRAVITY, Quadrotor

TICK_HZ = 1000
RATE_DIVIDER = 2  # 500 Hz
GUIDANCE_DIVIDER = 5  # 200 Hz
FORCE_MAGIC = 21196.0
OFFBOARD_MIN_GAP_S = 0.5  # > 2 Hz
OFFBOARD_WARMUP_S = 0.0
"""How long set-points must have streamed (at > 2 Hz) before OFFBOARD is accepted. 0 is PX4's own check
(commander's OffboardChecks: one set-point within COM_OF_LOSS_T), which MAVSDK's published offboard examples
need; a positive value enforces the > 2 Hz stream PX4's documentation asks companions for."""
UNARMABLE = frozenset({BoardMode.LAND, BoardMode.RTL})
# COM_OBL_RC_ACT → mode (6 terminate and 7 disarm are handled apart). Without RC, position/altitude/manual hold.
_FAILSAFE = dict(enumerate((BoardMode.POSCTL, BoardMode.ALTCTL, BoardMode.STABILIZED, BoardMode.RTL,
                            BoardMode.LAND, BoardMode.HOLD)))  # fmt: skip


class Airframe(Protocol):
    """What the board needs of the vehicle: the airframe state and its four rotor inputs."""

    @property
    def quad(self) -> Quadrotor: ...

    def set_rotor_commands(self, commands: FloatArray) -> None: ...


class RefusalReason(enum.Enum):
    """Why a command was refused (the COMMAND_ACK result follows from it)."""

    NOT_ON_GROUND = "not on the ground"
    UNARMABLE_MODE = "mode does not allow arming"
    NO_OFFBOARD_SIGNAL = "offboard set-points not streaming at > 2 Hz"
    IN_AIR = "in air: disarm refused without force"
    NO_MODE = "no such mode"
    NOT_GUIDED_AND_ARMED = "takeoff needs GUIDED and armed (ArduCopter)"


@dataclass(frozen=True, slots=True)
class FlightEvent:
    """Something the board did by itself (failsafe, auto-disarm), for logs and tests."""

    time_s: float
    what: str


class FlightCore:
    """Arming, modes and the control cascade of the emulated board."""

    def __init__(
        self,
        airframe: Airframe,
        params: ParamStore,
        *,
        mass_kg: float | None = None,
        offboard_warmup_s: float = OFFBOARD_WARMUP_S,
        flavour: Flavour = Flavour.PX4,
    ) -> None:
        quad = airframe.quad
        self.airframe = airframe
        self.params = params
        self.flavour = flavour
        self._climb_i = 0.0
        self.armed = False
        self.mode = BoardMode.POSCTL
        # PX4's UserModeIntention: the last mode asked for that allows arming; a disarm returns to it, so a board
        # that landed in LAND (which refuses arming) can be armed again without a mode change.
        self._mode_after_disarm = BoardMode.POSCTL
        self.home = quad.state.position_m.copy()
        self.events: list[FlightEvent] = []
        self.failsafe = False  # a failsafe chose the mode; cleared by a commanded mode or disarm
        self._mass = quad.params.mass_kg if mass_kg is None else mass_kg
        self._warmup = offboard_warmup_s
        self._max_total = 4.0 * quad.params.max_thrust_per_motor_n
        self._base_gains = FlightGains()
        self._mixer = Mixer(quad.params)
        self._rate = RateController(self._base_gains, quad.params)
        self._pos = PositionController(self._base_gains, quad.params, self._mass)
        self._att = AttitudeController(self._base_gains)
        self.apply_params()
        self._setpoint: Setpoint | None = None
        self._setpoint_times: deque[float] = deque(maxlen=64)
        self._target = quad.state.position_m.copy()
        self._yaw_sp = self._heading()
        self._climb_to: float | None = None
        self._att_sp = AttitudeSetpoint(np.eye(3), 0.0)
        self._rates_sp = np.zeros(3)
        self._collective = 0.0
        self._landed_since: float | None = None
        self._armed_at = 0.0
        self.motors = np.zeros(4)
        self.battery = BatteryModel()

    # -- state -----------------------------------------------------------------------------------------------

    @property
    def quad(self) -> Quadrotor:
        return self.airframe.quad

    @property
    def on_ground(self) -> bool:
        return bool(self.quad.state.on_ground)

    def _heading(self) -> float:
        R = self.quad.state.attitude
        return float(math.atan2(R[1, 0], R[0, 0]))

    def _p(self, px4_name: str) -> float:
        """A parameter by its PX4 name, in PX4's units, whatever the flavour stores."""
        if self.flavour is Flavour.ARDUPILOT:
            return ardupilot_value(px4_name, self.params[PX4_TO_ARDUPILOT[px4_name][0]])
        return self.params[px4_name]

    @property
    def _px4(self) -> bool:
        return self.flavour is Flavour.PX4

    def apply_params(self) -> None:
        """Rebuild the loops from the parameters that map onto them (MC_*_P, MC_*RATE_MAX, tilt, speed)."""
        gains = replace(
            self._base_gains,
            attitude_p=(self._p("MC_ROLL_P"), self._p("MC_PITCH_P"), self._p("MC_YAW_P")),
            max_rate_rad_s=(
                math.radians(self._p("MC_ROLLRATE_MAX")),
                math.radians(self._p("MC_PITCHRATE_MAX")),
                math.radians(self._p("MC_YAWRATE_MAX")),
            ),
            max_tilt_rad=math.radians(self._p("MPC_TILTMAX_AIR")),
            max_speed_m_s=min(self._p("MPC_XY_VEL_MAX"), self._base_gains.max_speed_m_s),
        )
        self._att = AttitudeController(gains)
        self._pos = PositionController(gains, self.quad.params, self._mass)

    # -- set-points and commands -----------------------------------------------------------------------------

    def offer_setpoint(self, setpoint: Setpoint, now: float) -> None:
        """A set-point arrived (kept in every mode, used in OFFBOARD)."""
        self._setpoint = setpoint
        self._setpoint_times.append(now)

    def offboard_signal(self, now: float) -> bool:
        """PX4's check (a set-point within COM_OF_LOSS_T), or with a warm-up: set-points at > 2 Hz for the last
        ``offboard_warmup_s`` (up to 1 s), the newest fresh."""
        if self._warmup <= 0.0:
            return bool(self._setpoint_times) and now - self._setpoint_times[-1] < self._p("COM_OF_LOSS_T")
        times = [t for t in self._setpoint_times if now - t <= max(1.0, self._warmup)]
        if not times or now - times[-1] >= OFFBOARD_MIN_GAP_S or now - times[0] < self._warmup:
            return False
        return all(b - a < OFFBOARD_MIN_GAP_S for a, b in itertools.pairwise(times))

    def arm(self, now: float, force: bool) -> RefusalReason | None:
        if self.armed:
            return None
        if not force:
            if not self.on_ground:
                return RefusalReason.NOT_ON_GROUND
            if self.mode in UNARMABLE:
                return RefusalReason.UNARMABLE_MODE
            if self.mode is BoardMode.OFFBOARD and self._px4 and not self.offboard_signal(now):
                return RefusalReason.NO_OFFBOARD_SIGNAL
        self.armed = True
        self._armed_at = now
        self._landed_since = now if self.on_ground else None
        self.home = self.quad.state.position_m.copy()
        self._reset_loops()
        self._enter(self.mode)
        return None

    def disarm(self, now: float, force: bool, why: str = "command") -> RefusalReason | None:
        if not self.armed:
            return None
        if not force and not self.on_ground:
            return RefusalReason.IN_AIR
        self.armed = False
        self.failsafe = False
        self.motors = np.zeros(4)
        self.airframe.set_rotor_commands(self.motors)
        self.events.append(FlightEvent(now, f"disarmed ({why})"))
        if self._px4 and self.mode is not self._mode_after_disarm:  # ArduCopter keeps its mode
            self._enter(self._mode_after_disarm)
        return None

    def set_mode(self, mode: BoardMode, now: float) -> RefusalReason | None:
        if mode is BoardMode.OFFBOARD and self._px4 and not self.offboard_signal(now):
            return RefusalReason.NO_OFFBOARD_SIGNAL  # ArduCopter enters GUIDED without a stream and holds
        self.failsafe = False
        self._intend(mode)
        self._enter(mode)
        return None

    def takeoff(self, altitude_m: float | None, now: float) -> RefusalReason | None:
        """AUTO.TAKEOFF to ``altitude_m`` above home, raised to MIS_TAKEOFF_ALT as PX4's navigator does."""
        if not self._px4 and (not self.armed or self.mode is not BoardMode.OFFBOARD):
            return RefusalReason.NOT_GUIDED_AND_ARMED  # ArduCopter takes off only armed, in GUIDED
        self._setpoint = None if not self._px4 else self._setpoint
        minimum = self._p("MIS_TAKEOFF_ALT")
        alt = minimum if altitude_m is None or not math.isfinite(altitude_m) else max(altitude_m, minimum)
        self.failsafe = False
        self._intend(BoardMode.TAKEOFF)
        self._enter(BoardMode.TAKEOFF)
        self._climb_to = float(self.home[2] + max(alt, 0.5))
        return None

    def _intend(self, mode: BoardMode) -> None:
        """A mode asked for (a command, or PX4's own switch to HOLD after a take-off), not one a failsafe chose."""
        if mode not in UNARMABLE:
            self._mode_after_disarm = mode

    def _enter(self, mode: BoardMode) -> None:
        s = self.quad.state
        if mode is not self.mode or mode is not BoardMode.OFFBOARD:
            self._target = s.position_m.copy()
            self._yaw_sp = self._heading()
        self.mode = mode
        if mode is BoardMode.TAKEOFF and self._climb_to is None:
            self._climb_to = float(self.home[2] + self._p("MIS_TAKEOFF_ALT"))

    def _reset_loops(self) -> None:
        self._rate.reset()
        self._pos.reset()

    # -- the cascade -------------------------------------------------------------------------------------------

    def tick(self, n: int, now: float) -> None:
        """One 1 kHz master tick: supervision and guidance at 200 Hz, the rate loop at 500 Hz."""
        if n % GUIDANCE_DIVIDER == 0:
            self.battery.step(self._collective / self._hover_fraction(), self.armed, GUIDANCE_DIVIDER / TICK_HZ)
            self._supervise(now)
            if self.armed:
                self._guidance(now, GUIDANCE_DIVIDER / TICK_HZ)
        if n % RATE_DIVIDER == 0:
            self._rate_loop(RATE_DIVIDER / TICK_HZ)

    def _supervise(self, now: float) -> None:
        if self.on_ground:
            self._landed_since = now if self._landed_since is None else self._landed_since
        else:
            self._landed_since = None
        if self.armed and self.mode is BoardMode.OFFBOARD and self._setpoint_times:  # PX4: no failsafe disarmed
            age = now - self._setpoint_times[-1]
            if age > self._p("COM_OF_LOSS_T"):
                self._offboard_lost(now) if self._px4 else self._guided_timeout(now)
        if not self.armed or self._landed_since is None:
            return
        landed_for = now - self._landed_since
        in_air_before = self._landed_since > self._armed_at + 1e-9
        limit = self._p("COM_DISARM_LAND") if in_air_before else self._p("COM_DISARM_PRFLT")
        if self.mode is BoardMode.LAND and landed_for > self._p("COM_DISARM_LAND") > 0:
            self.disarm(now, True, "landed")
        elif limit > 0 and landed_for > limit and self.mode is not BoardMode.TAKEOFF and self._idle():
            self.disarm(now, True, "auto-disarm on ground")

    def _offboard_lost(self, now: float) -> None:
        action = int(self.params["COM_OBL_RC_ACT"])  # PX4 only: ArduCopter never leaves GUIDED for this
        self.events.append(FlightEvent(now, f"offboard lost: COM_OBL_RC_ACT={action}"))
        self.failsafe = True
        if action == 6:
            self.disarm(now, True, "terminate")
        elif action == 7:
            self.disarm(now, True, "offboard loss")
        self._enter(_FAILSAFE.get(action, BoardMode.HOLD))

    def _guided_timeout(self, now: float) -> None:
        """ArduCopter: an attitude target older than GUID_TIMEOUT gives way to a hold; position targets persist."""
        if isinstance(self._setpoint, OffboardAttitudeTarget):
            self.events.append(FlightEvent(now, "attitude target timed out: hold"))
            self._setpoint = None
            self._target = self.quad.state.position_m.copy()

    def _idle(self) -> bool:
        return self._collective < 0.5 * self._hover_fraction()

    def _hover_fraction(self) -> float:
        return self._mass * GRAVITY / self._max_total

    def _guidance(self, now: float, dt: float) -> None:
        mode = self.mode
        if mode is BoardMode.OFFBOARD and isinstance(self._setpoint, OffboardAttitudeTarget):
            self._attitude_target(self._setpoint, dt)
            return
        position: FloatArray | None = self._target
        velocity: FloatArray | None = None
        if mode is BoardMode.OFFBOARD and isinstance(self._setpoint, PositionTarget):
            if self._position_target(self._setpoint, dt):
                return
            position, velocity = _axes(self._setpoint, self.quad.state.position_m)
        elif mode is BoardMode.TAKEOFF:
            position = self._climb(dt)
        elif mode is BoardMode.LAND:
            position, velocity = self._descend(dt)
        elif mode is BoardMode.RTL:
            position = self._return_home(now)
        elif self.on_ground and self._target[2] <= self.quad.state.position_m[2] + 0.05:
            self._idle_on_ground()
            return
        s = self.quad.state
        self._att_sp = self._pos.update(s.position_m, s.velocity_m_s, s.attitude, position, velocity, self._yaw_sp, dt)
        self._attitude_loop(0.0)

    def _idle_on_ground(self) -> None:
        self._pos.reset()
        self._rate.reset()
        self._att_sp = AttitudeSetpoint(attitude_from_thrust_axis(np.array([0.0, 0.0, 1.0]), self._yaw_sp), 0.0)
        self._rates_sp = np.zeros(3)
        self._collective = 0.0

    def _attitude_target(self, sp: OffboardAttitudeTarget, dt: float) -> None:
        thrust = self._hover_fraction() if sp.thrust is None else sp.thrust
        if not self._px4 and sp.thrust is not None and not int(self.params["GUID_OPTIONS"]) & GUID_OPTION_THRUST:
            up, down = self.params["WPNAV_SPEED_UP"] * 0.01, self.params["WPNAV_SPEED_DN"] * 0.01
            thrust = self._climb_collective(climb_rate(sp.thrust, up, down), dt)
        rates = np.zeros(3) if sp.body_rates is None else sp.body_rates
        self._collective = thrust
        if sp.attitude is not None:
            self._rates_sp = self._att.update(self.quad.state.attitude, sp.attitude, float(rates[2]))
        else:
            self._rates_sp = rates

    def _climb_collective(self, climb_m_s: float, dt: float) -> float:
        """Collective that flies a vertical speed (GUIDED's thrust-as-climb-rate), tilt compensated."""
        s = self.quad.state
        error = climb_m_s - float(s.velocity_m_s[2])
        self._climb_i = float(np.clip(self._climb_i + error * dt, -2.0, 2.0))
        accel = 3.0 * error + 0.5 * self._climb_i + GRAVITY
        tilt = max(float(s.attitude[2, 2]), 0.5)
        return float(np.clip(self._mass * accel / tilt / self._max_total, 0.0, 1.0))

    def _position_target(self, sp: PositionTarget, dt: float) -> bool:
        """Heading from the target; an acceleration-only target is flown here directly (True)."""
        if sp.yaw is not None:
            self._yaw_sp = sp.yaw
        elif sp.yaw_rate is not None:
            self._yaw_sp = float(self._yaw_sp + sp.yaw_rate * dt)
        if sp.position is not None or sp.velocity is not None or sp.acceleration is None:
            return False
        accel = np.nan_to_num(sp.acceleration) + np.array([0.0, 0.0, GRAVITY])
        accel[2] = max(accel[2], 0.2 * GRAVITY)
        R = self.quad.state.attitude
        self._att_sp = AttitudeSetpoint(
            attitude_from_thrust_axis(accel, self._yaw_sp),
            float(np.clip(self._mass * float(accel @ R[:, 2]) / self._max_total, 0.0, 1.0)),
        )
        self._attitude_loop(0.0)
        return True

    def _climb(self, dt: float) -> FloatArray:
        goal = self._climb_to if self._climb_to is not None else self.home[2] + self._p("MIS_TAKEOFF_ALT")
        self._target[2] = min(goal, self._target[2] + self._p("MPC_TKO_SPEED") * dt)
        if abs(self.quad.state.position_m[2] - goal) < 0.1:
            self._climb_to = None
            after = BoardMode.HOLD if self._px4 else BoardMode.OFFBOARD  # ArduCopter stays in GUIDED
            self._intend(after)
            self._enter(after)
            self._target[2] = goal
        return self._target

    def _descend(self, dt: float) -> tuple[FloatArray, FloatArray]:
        """Horizontal position hold, vertical velocity only (MPC_LAND_SPEED), as PX4's land does."""
        speed = self._p("MPC_LAND_SPEED")
        self._target[2] = self.quad.state.position_m[2]
        return self._target, np.array([0.0, 0.0, -speed])

    def _return_home(self, now: float) -> FloatArray:
        s = self.quad.state
        offset = self.home[:2] - s.position_m[:2]
        if float(np.linalg.norm(offset)) < 0.3 and float(np.linalg.norm(s.velocity_m_s)) < 0.3:
            self._enter(BoardMode.LAND)
            return self._target
        self._target[:2] = self.home[:2]
        return self._target

    def _attitude_loop(self, yaw_rate_ff: float) -> None:
        sp = self._att_sp
        self._collective = sp.thrust_fraction
        self._rates_sp = self._att.update(self.quad.state.attitude, sp.attitude, yaw_rate_ff)

    def _rate_loop(self, dt: float) -> None:
        if not self.armed:
            self.motors = np.zeros(4)
            self._rate.reset()
        else:
            in_air = not self.on_ground or self._collective > self._hover_fraction() * 0.8
            rates, rates_sp = as_vec3(self.quad.state.rates_rad_s), as_vec3(self._rates_sp)
            torque = self._rate.update_scalar(rates, rates_sp, dt, integrate=in_air)
            self.motors = self._mixer.mix(self._collective * self._max_total, torque)
        self.airframe.set_rotor_commands(self.motors)


def _axes(sp: PositionTarget, here: FloatArray) -> tuple[FloatArray | None, FloatArray | None]:
    """Per-axis set-points as the position loop takes them: an axis without a position target is not pulled
    anywhere (its target is where the airframe is), one without a velocity target has no feed-forward."""
    position = None if sp.position is None else np.where(np.isnan(sp.position), here, sp.position)
    velocity = None if sp.velocity is None else np.nan_to_num(sp.velocity)
    return position, velocity
