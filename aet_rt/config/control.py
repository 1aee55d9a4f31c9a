"""Controller gains and limits (docs/control-and-planning.md#arm-control-cascade; docs/architecture.md#the-vehicle).

YAML uses the paper's edge units (kg·cm, mm, degrees) named in the key; the ``*_si`` properties convert once.
"""

from __future__ import annotations

import math

from pydantic import Field, model_validator

from aet_rt.config.base import ConfigModel

KGCM_TO_NM = 9.80665e-2  # 1 kg·cm of torque in N·m
MM_TO_M = 1e-3


class ArmControlConfig(ConfigModel):
    """Per-motor cascade: τ_d = sat(K_l·e), v_d = sat(K_τP·e_τ + K_τI∫e_τ)."""

    length_gain_kgcm_per_mm: float = Field(default=0.2, ge=0.0, le=100.0, description="K_l")
    torque_kp_mm_s_per_kgcm: float = Field(default=68.0, ge=0.0, le=1000.0, description="K_τP")
    torque_ki_mm_s2_per_kgcm: float = Field(default=390.0, ge=0.0, le=1000.0, description="K_τI")
    integral_limit_mm_s: float = Field(default=5.0, ge=0.0, le=100.0, description="anti-windup clamp on the I term")
    tension_limit_kgcm: float = Field(
        default=1.0, gt=0.0, le=4.5, description="τ_max; 4.5 kg·cm is the STS3032 stall torque"
    )
    tension_floor_kgcm: float = Field(default=0.05, ge=0.0, le=4.5, description="below this a tendon is taken as slack")
    motor_speed_limit_mm_s: float = Field(
        default=10.0, gt=0.0, le=100.0, description="v_max (authors' max-speed log: 10)"
    )
    motor_acceleration_limit_mm_s2: float = Field(default=50.0, gt=0.0, le=10000.0)

    @model_validator(mode="after")
    def _floor_below_limit(self) -> ArmControlConfig:
        if self.tension_floor_kgcm >= self.tension_limit_kgcm:
            raise ValueError("tension_floor_kgcm must be below tension_limit_kgcm")
        return self

    @property
    def length_gain_si(self) -> float:
        """K_l in N·m per m."""
        return self.length_gain_kgcm_per_mm * KGCM_TO_NM / MM_TO_M

    @property
    def torque_kp_si(self) -> float:
        """K_τP in (m/s) per N·m."""
        return self.torque_kp_mm_s_per_kgcm * MM_TO_M / KGCM_TO_NM

    @property
    def torque_ki_si(self) -> float:
        """K_τI in (m/s²) per N·m."""
        return self.torque_ki_mm_s2_per_kgcm * MM_TO_M / KGCM_TO_NM

    @property
    def integral_limit_m_s(self) -> float:
        return self.integral_limit_mm_s * MM_TO_M

    @property
    def tension_limit_nm(self) -> float:
        return self.tension_limit_kgcm * KGCM_TO_NM

    @property
    def tension_floor_nm(self) -> float:
        return self.tension_floor_kgcm * KGCM_TO_NM

    @property
    def motor_speed_limit_m_s(self) -> float:
        return self.motor_speed_limit_mm_s * MM_TO_M

    @property
    def motor_acceleration_limit_m_s2(self) -> float:
        return self.motor_acceleration_limit_mm_s2 * MM_TO_M


class UavControlConfig(ConfigModel):
    """100 Hz position/velocity loop producing attitude + thrust set-points for the flight board."""

    position_kp_per_s: float = Field(default=1.0, ge=0.0, le=20.0, description="velocity set-point per metre of error")
    velocity_kp_per_s: float = Field(default=2.0, ge=0.0, le=50.0, description="acceleration per m/s of error")
    velocity_ki_per_s2: float = Field(default=0.4, ge=0.0, le=50.0)
    velocity_limit_m_s: float = Field(default=1.0, gt=0.0, le=10.0)
    acceleration_limit_m_s2: float = Field(default=3.0, gt=0.0, le=20.0)
    tilt_limit_deg: float = Field(default=25.0, gt=0.0, le=60.0)
    yaw_rate_limit_deg_s: float = Field(default=60.0, gt=0.0, le=360.0)
    hover_thrust: float = Field(default=0.5, gt=0.0, lt=1.0, description="normalised thrust in hover (~50 %)")
    thrust_min: float = Field(default=0.1, ge=0.0, le=1.0)
    thrust_max: float = Field(default=0.85, ge=0.0, le=1.0)
    arm_moment_feedforward: bool = Field(
        default=True, description="feed the arm's moment (as an attitude offset) and the reaction of its motion "
        "(into the thrust vector) forward to the flight board (control/arm_feed_forward.py); off for A/B")
    # The board's roll/pitch loops, for turning the moment into an attitude offset (inertia-scaled, as the
    # emulator's FlightGains; on PX4 MC_ROLL_P and MC_ROLLRATE_P/I divided by the normalised-torque scale).
    board_attitude_p_per_s: float = Field(default=7.0, gt=0.0, le=50.0, description="rad/s per rad")
    board_rate_p_per_s: float = Field(default=18.0, gt=0.0, le=500.0, description="rad/s² per rad/s")
    board_rate_i_per_s2: float = Field(default=10.0, ge=0.0, le=500.0, description="rad/s³ per rad/s")
    arm_moment_offset_limit_deg: float = Field(default=5.0, gt=0.0, le=20.0)

    @model_validator(mode="after")
    def _thrust_order(self) -> UavControlConfig:
        if not self.thrust_min < self.hover_thrust < self.thrust_max:
            raise ValueError("need thrust_min < hover_thrust < thrust_max")
        return self

    @property
    def tilt_limit_rad(self) -> float:
        return math.radians(self.tilt_limit_deg)

    @property
    def arm_moment_offset_limit_rad(self) -> float:
        return math.radians(self.arm_moment_offset_limit_deg)

    @property
    def yaw_rate_limit_rad_s(self) -> float:
        return math.radians(self.yaw_rate_limit_deg_s)


class ControlConfig(ConfigModel):
    arm: ArmControlConfig = ArmControlConfig()
    uav: UavControlConfig = UavControlConfig()
