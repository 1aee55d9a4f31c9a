"""The arm's physical response to its reels, for estimates of what is physically there (e.g. its COM moment).

The encoders say where the reels are; the sections get there later. Each section's configuration w follows the
shape the tendons impose, w_cmd = map(D after the reels' play), as a second-order system (the sections' own mass
on the backbone's stiffness and damping), drooping towards a lateral gravity component. :class:`ArmResponseModel`
runs that model at the caller's rate, discretised exactly for an input ramping linearly between two readings
(first-order hold), so it is the same model at 100 Hz or 500 Hz.

:data:`SIM_ARM_RESPONSE` holds the values identified from the simulator's arm (tools/experiments/
arm_response_id.py); the authors' fast-move log (file 3) is the plausibility check for a real arm.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from aet_rt.kinematics.shape import ArmConfiguration

FloatArray = NDArray[np.float64]
N_MOTORS = 6


@dataclass(frozen=True, slots=True)
class ArmResponse:
    natural_frequency_hz: float = 3.0
    damping_ratio: float = 0.7
    backlash_m: float = 0.0003  # total play of each reel's tendon pair
    gravity_sag_rad_per_g: float = 0.02  # a section's lateral droop per g of lateral gravity in the base frame

    def __post_init__(self) -> None:
        if not (self.natural_frequency_hz > 0.0 and self.damping_ratio > 0.0):
            raise ValueError("natural_frequency_hz and damping_ratio must be positive")
        if not (self.backlash_m >= 0.0 and math.isfinite(self.gravity_sag_rad_per_g)):
            raise ValueError("backlash_m must be >= 0 and gravity_sag_rad_per_g finite")


# Fitted by tools/experiments/arm_response_id.py (its default 30 s multi-sine on the held arm, 100 Hz encoders
# vs the World's configuration): configuration RMSE 1.65° for the encoder shape, 0.09° for this model. The
# gravity sag is the physics' own value (the fit runs level, where it is unobservable).
SIM_ARM_RESPONSE = ArmResponse(natural_frequency_hz=3.04, damping_ratio=0.72, backlash_m=0.00028)


def _foh_matrices(omega: float, zeta: float, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """x⁺ = Φ·x + Γ0·u0 + Γ1·u1 for ẍ = ω²(u − x) − 2ζω·ẋ with u ramping from u0 to u1 over dt."""
    a = np.array([[0.0, 1.0], [-(omega**2), -2.0 * zeta * omega]])
    b = np.array([[0.0], [omega**2]])
    m = np.zeros((4, 4))
    m[:2, :2], m[:2, 2:3], m[2, 3] = a * dt, b * dt, 1.0
    e = expm(m)
    phi, g1, g2 = e[:2, :2], e[:2, 2], e[:2, 3]  # g1: hold term, g2: ramp term (per unit of Δu)
    return phi, g1 - g2, g2


class ArmResponseModel:
    """Streaming reel displacements (m, motor order) → the sections' modelled physical configuration."""

    def __init__(self, shape_from_motors_m: Callable[[FloatArray], ArmConfiguration], response: ArmResponse) -> None:
        self._shape_from_motors = shape_from_motors_m
        self.response = response
        self._omega = 2.0 * math.pi * response.natural_frequency_hz
        self._played: FloatArray | None = None
        self._x = np.zeros((2, 6))  # rows: w (row-major section, axis), ẇ
        self._u = np.zeros(6)
        self._cache: dict[float, tuple[FloatArray, FloatArray, FloatArray]] = {}

    def reset(self) -> None:
        self._played = None

    @property
    def shape(self) -> ArmConfiguration:
        return ArmConfiguration(self._x[0].reshape(3, 2).copy())

    def update(self, d_m: FloatArray, dt: float, gravity_base: FloatArray | None = None) -> ArmConfiguration:
        """One reading of D (6,) m taken ``dt`` s after the previous; ``gravity_base`` is g's direction in B."""
        d = np.asarray(d_m, dtype=np.float64).reshape(N_MOTORS)
        if not (np.all(np.isfinite(d)) and math.isfinite(dt) and dt >= 0.0):
            raise ValueError("update needs finite D and dt >= 0")
        half = 0.5 * self.response.backlash_m
        first = self._played is None
        self._played = d.copy() if self._played is None else self._played.clip(d - half, d + half)
        u = np.asarray(self._shape_from_motors(self._played).w, dtype=np.float64).reshape(6)
        if gravity_base is not None:
            g = np.asarray(gravity_base, dtype=np.float64).reshape(3)
            k = self.response.gravity_sag_rad_per_g
            u = u + np.array([k * -g[1], k * g[0]] * 3)  # np.tile costs more than the rest of the step
        if first:  # start at rest on the first reading: the arm is taken as settled
            self._x = np.vstack([u, np.zeros(6)])
        elif dt > 0.0:
            phi, g0, g1 = self._matrices(dt)
            self._x = phi @ self._x + np.outer(g0, self._u) + np.outer(g1, u)
        self._u = u
        return self.shape

    def _matrices(self, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        key = round(dt, 9)
        if key not in self._cache:
            if len(self._cache) > 16:  # a jittery caller: keep the cache small
                self._cache.clear()
            self._cache[key] = _foh_matrices(self._omega, self.response.damping_ratio, dt)
        return self._cache[key]
