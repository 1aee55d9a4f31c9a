"""Vehicle geometry, limits, masses and the arm calibration block (``configs/vehicle.yaml``).

The YAML carries units in its key names (``length_mm``, ``mass_g``, ``alpha_max_deg``); the ``*_m``, ``*_kg``,
``*_rad`` properties convert them to SI once. Numbers are range-checked so that a typo is refused by name.
"""

from __future__ import annotations

import math

from pydantic import Field, model_validator

from aet_rt.config.base import ConfigModel
from aet_rt.config.calibration import ArmCalibration

G_PER_KG = 1000.0
MM_PER_M = 1000.0


class SectionConfig(ConfigModel):
    """One constant-curvature section (docs/arm-model.md)."""

    length_mm: float = Field(default=211.0, gt=50.0, le=500.0)
    tendon_radius_mm: float = Field(default=25.0, gt=1.0, le=60.0)
    alpha_max_deg: float = Field(default=120.0, gt=0.0, le=180.0)
    # backbone + spacers, spread uniformly along the arc; end disk + IMU, a point mass at its centre
    mass_g: float = Field(default=45.0, ge=0.0, le=1000.0)
    end_disk_mass_g: float = Field(default=6.7, ge=0.0, le=500.0)

    @property
    def length_m(self) -> float:
        return self.length_mm / MM_PER_M

    @property
    def tendon_radius_m(self) -> float:
        return self.tendon_radius_mm / MM_PER_M

    @property
    def alpha_max_rad(self) -> float:
        return math.radians(self.alpha_max_deg)

    @property
    def mass_kg(self) -> float:
        return self.mass_g / G_PER_KG

    @property
    def end_disk_mass_kg(self) -> float:
        return self.end_disk_mass_g / G_PER_KG


def _default_sections() -> tuple[SectionConfig, SectionConfig, SectionConfig]:
    return (
        SectionConfig(alpha_max_deg=105.0),
        SectionConfig(alpha_max_deg=120.0),
        SectionConfig(alpha_max_deg=132.0),
    )


class ArmConfig(ConfigModel):
    """The arm: base offset below the UAV centre (R_V^B = R_y(π) is fixed by the model), sections, tool, payload."""

    base_offset_mm: float = Field(default=140.0, ge=0.0, le=500.0, description="d in T_V^B = [R_y(π), (0, 0, −d)]")
    sections: tuple[SectionConfig, SectionConfig, SectionConfig] = Field(default_factory=_default_sections)
    tool_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tool_mass_g: float = Field(default=0.0, ge=0.0, le=1000.0)
    payload_mass_g: float = Field(default=0.0, ge=0.0, le=800.0)

    @model_validator(mode="after")
    def _tool_offset_range(self) -> ArmConfig:
        if any(not math.isfinite(v) or abs(v) > 300.0 for v in self.tool_offset_mm):
            raise ValueError("tool_offset_mm components must be finite and within ±300 mm")
        return self

    @property
    def base_offset_m(self) -> float:
        return self.base_offset_mm / MM_PER_M

    @property
    def tool_offset_m(self) -> tuple[float, float, float]:
        x, y, z = self.tool_offset_mm
        return (x / MM_PER_M, y / MM_PER_M, z / MM_PER_M)

    @property
    def tool_mass_kg(self) -> float:
        return self.tool_mass_g / G_PER_KG

    @property
    def payload_mass_kg(self) -> float:
        return self.payload_mass_g / G_PER_KG

    @property
    def mass_kg(self) -> float:
        """Torso mass: sections and end disks (tool and payload excluded)."""
        return sum(s.mass_kg + s.end_disk_mass_kg for s in self.sections)


class MotorsConfig(ConfigModel):
    """The six reel servos: reel radius and the limits on tendon displacement D and its rate (motor space)."""

    reel_radius_mm: float = Field(default=10.0, gt=1.0, le=50.0, description="tendon mm per rad of servo shaft")
    # |D| per motor (max-bending log: ~58 mm); |Ḋ| per motor (max-speed log saturates at 10 mm/s)
    travel_limit_mm: float = Field(default=60.0, gt=0.0, le=200.0)
    speed_limit_mm_s: float = Field(default=10.0, gt=0.0, le=200.0)

    @property
    def reel_radius_m(self) -> float:
        return self.reel_radius_mm / MM_PER_M

    @property
    def travel_limit_m(self) -> float:
        return self.travel_limit_mm / MM_PER_M

    @property
    def speed_limit_m_s(self) -> float:
        return self.speed_limit_mm_s / MM_PER_M


class UavConfig(ConfigModel):
    """The quadrotor: 318 mm frame (arm 159 mm), 1.8 kg with the arm, ~50 % hover thrust."""

    mass_g: float = Field(default=1800.0, gt=100.0, le=10000.0, description="total, including the arm")
    inertia_kg_m2: tuple[float, float, float] = (0.0150, 0.0150, 0.0280)
    arm_length_mm: float = Field(default=159.0, gt=20.0, le=1000.0, description="rotor axis to centre")
    hover_throttle: float = Field(default=0.5, gt=0.05, lt=1.0)
    torque_per_thrust_m: float = Field(default=0.016, gt=0.0, le=0.2, description="rotor drag torque / thrust")
    # Rotor thrust T = k_f ω²; with ~1200 rad/s at hover, k_f = (1.8 kg · g / 4) / 1200² ≈ 3.1e-6 N·s²/rad².
    thrust_coefficient_n_s2: float = Field(default=3.1e-6, gt=0.0, le=1e-3)
    motor_time_constant_ms: float = Field(default=30.0, gt=0.0, le=500.0)
    linear_drag_n_s_m: tuple[float, float, float] = (0.30, 0.30, 0.45)

    @model_validator(mode="after")
    def _positive_vectors(self) -> UavConfig:
        if any(not (0.0 < v <= 10.0) for v in self.inertia_kg_m2):
            raise ValueError("inertia_kg_m2 components must be in (0, 10]")
        if any(not (0.0 <= v <= 20.0) for v in self.linear_drag_n_s_m):
            raise ValueError("linear_drag_n_s_m components must be in [0, 20]")
        return self

    @property
    def mass_kg(self) -> float:
        return self.mass_g / G_PER_KG

    @property
    def arm_length_m(self) -> float:
        return self.arm_length_mm / MM_PER_M

    @property
    def motor_time_constant_s(self) -> float:
        return self.motor_time_constant_ms / 1000.0

    def hover_rotor_speed_rad_s(self, g: float = 9.80665) -> float:
        return math.sqrt(self.mass_kg * g / (4.0 * self.thrust_coefficient_n_s2))

    def max_thrust_per_rotor_n(self, g: float = 9.80665) -> float:
        """Per-rotor maximum thrust implied by the hover throttle (thrust linear in throttle)."""
        return self.mass_kg * g / (4.0 * self.hover_throttle)


class VehicleConfig(ConfigModel):
    name: str = "aet"
    arm: ArmConfig = ArmConfig()
    motors: MotorsConfig = MotorsConfig()
    uav: UavConfig = UavConfig()
    calibration: ArmCalibration = ArmCalibration()

    @model_validator(mode="after")
    def _arm_lighter_than_vehicle(self) -> VehicleConfig:
        if self.arm.mass_kg + self.arm.tool_mass_kg >= self.uav.mass_kg:
            raise ValueError("arm + tool mass must be below the total vehicle mass (uav.mass_g includes the arm)")
        return self
