"""Physics of the tendon-driven arm: reel displacements → section shapes, tendon tensions, slack, reel loads.

Model (KINEMATICS.md §3, §5; reel loads sized from the authors' max-bending log, file 2, where ~47 mm of
section-1 travel (α ≈ 112°) needed ≈ 0.97 kg·cm of reel torque):

* Each motor's cumulative displacement D passes through a backlash (play) element, then the ideal cumulative map
  gives the shape the tendons impose, w_cmd,i = −(D_i − D_{i−1}) / ρ_i.
* The section follows w_cmd through stiff tendons with second-order dynamics (the arm's own mass and the
  backbone's damping) and sags under gravity in proportion to its compliance.
* Each reel carries an antagonistic pair: its load is the backbone's elastic moment plus the tendon stretch term
  and the distal sections' loads on the same tendons; each tendon of the pair has the assembly pretension minus
  the pair-sum deficit of discrete spacer disks (2L(1 − sinc(α/2n))), so large bends lose tension and a tendon
  whose tension reaches zero is slack.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.shape import ArmShape

FloatArray = NDArray[np.float64]
KG_CM = 0.0980665  # N·m


@dataclass(frozen=True, slots=True)
class ArmPhysicsParams:
    section_length_m: tuple[float, float, float] = (0.21, 0.21, 0.21)
    tendon_radius_m: tuple[float, float, float] = (0.0238, 0.024, 0.0208)
    reel_radius_m: float = 0.01
    elastic_reel_load_nm_per_m: tuple[float, float, float] = (2.04, 1.6, 1.2)
    tendon_stiffness_n_per_m: float = 4.0e4
    pretension_n: float = 2.5
    spacer_disks_per_section: int = 7
    natural_frequency_hz: float = 3.0
    damping_ratio: float = 0.7
    backlash_m: tuple[float, ...] = (0.0003,) * 6
    gravity_sag_rad_per_g: float = 0.02  # lateral droop of a section per g of lateral gravity component
    friction_nm: float = 0.004
    dynamic_load_factor: float = 0.3


@dataclass(frozen=True, slots=True)
class ArmPhysicsOutput:
    shape: ArmShape
    shape_rate: FloatArray  # (3, 2) rad/s
    reel_torque_nm: FloatArray  # (6,), sign of D: a reel holding a pull reports a negative load
    tendon_tension_n: FloatArray  # (6, 2): the pulling and the paying-out tendon of each pair
    slack: NDArray[np.bool_]  # (6, 2)


@dataclass(slots=True)
class _ArmState:
    w: FloatArray = field(default_factory=lambda: np.zeros((3, 2)))
    w_dot: FloatArray = field(default_factory=lambda: np.zeros((3, 2)))
    played_d: FloatArray = field(default_factory=lambda: np.zeros(6))
    last_d: FloatArray = field(default_factory=lambda: np.zeros(6))


class ArmPhysics:
    """Integrates the arm's shape from the six reels' displacements (metres, logs' order and sign)."""

    def __init__(self, params: ArmPhysicsParams | None = None) -> None:
        self.params = params or ArmPhysicsParams()
        self._state = _ArmState()
        self._rho = np.array(self.params.tendon_radius_m)

    @property
    def shape(self) -> ArmShape:
        return ArmShape(self._state.w.copy())

    def reset(self, w: FloatArray | None = None) -> None:
        self._state = _ArmState()
        if w is not None:
            self._state.w = np.array(w, dtype=np.float64).reshape(3, 2)
            self._state.played_d = self.motors_from_w(self._state.w)
            self._state.last_d = self._state.played_d.copy()

    def motors_from_w(self, w: FloatArray) -> FloatArray:
        own = -self._rho[:, None] * np.asarray(w).reshape(3, 2)
        return np.cumsum(own, axis=0).reshape(6)

    def commanded_w(self, d_m: FloatArray) -> FloatArray:
        d = np.asarray(d_m, dtype=np.float64).reshape(3, 2)
        own = np.diff(np.vstack([np.zeros((1, 2)), d]), axis=0)
        out: FloatArray = -own / self._rho[:, None]
        return out

    def step(self, dt: float, reel_d_m: FloatArray, gravity_base: FloatArray | None = None) -> ArmPhysicsOutput:
        """Advance by ``dt`` with reel displacements (6,) m; ``gravity_base`` is g's direction in the base frame."""
        p, s = self.params, self._state
        d = np.asarray(reel_d_m, dtype=np.float64).reshape(6)
        play = np.asarray(p.backlash_m) / 2.0
        s.played_d = np.clip(s.played_d, d - play, d + play)
        w_cmd = self.commanded_w(s.played_d)
        if gravity_base is not None:
            g = np.asarray(gravity_base, dtype=np.float64)
            # In the base frame B (z_B down the unbent arm), a lateral g component droops the sections towards it.
            w_cmd = w_cmd + p.gravity_sag_rad_per_g * np.array([-g[1], g[0]])[None, :]
        omega = 2.0 * np.pi * p.natural_frequency_hz
        w_ddot = omega**2 * (w_cmd - s.w) - 2.0 * p.damping_ratio * omega * s.w_dot
        s.w_dot = s.w_dot + w_ddot * dt
        s.w = s.w + s.w_dot * dt
        d_rate = (d - s.last_d) / dt if dt > 0.0 else np.zeros(6)
        s.last_d = d
        return self._loads(w_cmd, d_rate)

    def _loads(self, w_cmd: FloatArray, d_rate: FloatArray) -> ArmPhysicsOutput:
        p, s = self.params, self._state
        own_actual = -self._rho[:, None] * s.w
        k_e = np.asarray(p.elastic_reel_load_nm_per_m)[:, None]
        # Each reel carries its own section's elastic moment (its tendons end on that section's disk) plus the
        # reflected inertia/damping of the section catching up with the tendons, and Coulomb friction.
        omega = 2.0 * np.pi * p.natural_frequency_hz
        lag = own_actual + self._rho[:, None] * w_cmd  # how far the shape trails what the tendons impose (m)
        elastic = -k_e * own_actual
        dynamic = k_e * lag * p.dynamic_load_factor * (omega / (2.0 * np.pi))
        torque = (elastic + dynamic).reshape(6) - p.friction_nm * np.tanh(d_rate / 1e-3)
        delta_t = torque / p.reel_radius_m
        alpha = np.hypot(s.w[:, 0], s.w[:, 1])
        n = p.spacer_disks_per_section
        half = alpha / (2 * n)
        sinc = np.where(half > 1e-9, np.sin(half) / np.where(half > 1e-9, half, 1.0), 1.0)
        deficit = 2.0 * np.asarray(p.section_length_m) * (1.0 - sinc)
        pre = np.repeat(p.pretension_n - 0.5 * p.tendon_stiffness_n_per_m * deficit, 2)
        tension = np.stack([pre + np.abs(delta_t) / 2.0, pre - np.abs(delta_t) / 2.0], axis=-1)
        slack = tension <= 0.0
        return ArmPhysicsOutput(
            shape=ArmShape(s.w.copy()),
            shape_rate=s.w_dot.copy(),
            reel_torque_nm=torque,
            tendon_tension_n=np.maximum(tension, 0.0),
            slack=slack,
        )
