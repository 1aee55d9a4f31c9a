"""Physics of the tendon-driven arm: reel displacements → section shapes, tendon tensions, slack, reel loads.

Model (docs/arm-model.md#tendon-lengths, #centre-of-mass; reel loads sized from the authors' max-bending log,
file 2, where ~47 mm of section-1 travel (α ≈ 112°) needed ≈ 0.97 kg·cm of reel torque):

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

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.shape import ArmConfiguration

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
    shape: ArmConfiguration
    shape_rate: FloatArray  # (3, 2) rad/s
    reel_torque_nm: FloatArray  # (6,), sign of D: a reel holding a pull reports a negative load
    tendon_tension_n: FloatArray  # (6, 2): the pulling and the paying-out tendon of each pair
    slack: NDArray[np.bool_]  # (6, 2)


@dataclass(slots=True)
class _ArmState:
    """Row-major (section, axis) floats: numpy's per-call overhead on six numbers dominates the arithmetic."""

    w: list[float] = field(default_factory=lambda: [0.0] * 6)
    w_dot: list[float] = field(default_factory=lambda: [0.0] * 6)
    played_d: list[float] = field(default_factory=lambda: [0.0] * 6)
    last_d: list[float] = field(default_factory=lambda: [0.0] * 6)


class ArmPhysics:
    """Integrates the arm's shape from the six reels' displacements (metres, logs' order and sign)."""

    def __init__(self, params: ArmPhysicsParams | None = None) -> None:
        self.params = params or ArmPhysicsParams()
        self._state = _ArmState()
        self._rho = np.array(self.params.tendon_radius_m)
        p = self.params
        self._rho6 = [float(p.tendon_radius_m[j // 2]) for j in range(6)]
        self._k_e6 = [float(p.elastic_reel_load_nm_per_m[j // 2]) for j in range(6)]
        self._play = [float(b) / 2.0 for b in p.backlash_m]
        self._omega = 2.0 * math.pi * p.natural_frequency_hz
        self._last: tuple[list[float], list[float], list[float]] = ([0.0] * 6, [0.0] * 6, [0.0] * 6)
        self._output: ArmPhysicsOutput | None = None

    @property
    def shape(self) -> ArmConfiguration:
        return ArmConfiguration(np.array(self._state.w).reshape(3, 2))

    def reset(self, w: FloatArray | None = None) -> None:
        self._state = _ArmState()
        if w is not None:
            w6 = np.array(w, dtype=np.float64).reshape(6)
            self._state.w = w6.tolist()
            self._state.played_d = self.motors_from_w(w6).tolist()
            self._state.last_d = list(self._state.played_d)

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
        d = np.asarray(reel_d_m, dtype=np.float64).reshape(6).tolist()
        g = None if gravity_base is None else np.asarray(gravity_base, dtype=np.float64).reshape(3).tolist()
        self.advance(dt, d, g)
        return self.last_output()

    def advance(self, dt: float, d: Sequence[float], g: Sequence[float] | None = None) -> list[float]:
        """:meth:`step` on plain floats, returning only the reel torques (6,) N·m; :meth:`last_output` has the rest
        (the World's hot path: building the output's arrays at every step cost as much as the physics).

        One pass over the six (section, axis) entries, row-major, with min/max written as the comparisons they
        make (builtin calls and per-list comprehensions cost more than the arithmetic)."""
        if len(d) != 6:
            raise ValueError(f"need 6 reel displacements, got {len(d)}")
        p, s = self.params, self._state
        rho, play, k_e = self._rho6, self._play, self._k_e6
        sag_x = sag_y = 0.0
        if g is not None:
            # In the base frame B (z_B down the unbent arm), a lateral g component droops the sections towards it.
            sag_x, sag_y = p.gravity_sag_rad_per_g * -g[1], p.gravity_sag_rad_per_g * g[0]
        omega = self._omega
        k_p, k_d = omega**2, 2.0 * p.damping_ratio * omega
        # each reel carries its own section's elastic moment (its tendons end on that section's disk) plus the
        # reflected inertia/damping of the section catching up with the tendons, and Coulomb friction
        dyn, friction = p.dynamic_load_factor * (omega / (2.0 * math.pi)), p.friction_nm
        old_played, old_w, old_w_dot, last_d = s.played_d, s.w, s.w_dot, s.last_d
        played, w, w_dot, torque, w_cmd = [0.0] * 6, [0.0] * 6, [0.0] * 6, [0.0] * 6, [0.0] * 6
        for j in range(6):
            dj, q = d[j], play[j]
            lo, hi = dj - q, dj + q
            x = old_played[j]
            x = lo if lo > x else x  # min(max(x, lo), hi): the backlash
            played[j] = x = hi if hi < x else x
            # w_cmd,i = −(D_i − D_{i−1}) / ρ_i (cumulative map)
            c = -(x - (played[j - 2] if j >= 2 else 0.0)) / rho[j]
            if g is not None:
                c = c + (sag_x if j % 2 == 0 else sag_y)
            w_cmd[j] = c
            wj, v = old_w[j], old_w_dot[j]
            w_dot[j] = v = v + (k_p * (c - wj) - k_d * v) * dt
            w[j] = wj = wj + v * dt
            rate = (dj - last_d[j]) / dt if dt > 0.0 else 0.0
            own_actual = -rho[j] * wj
            lag = own_actual + rho[j] * c  # how far the shape trails what the tendons impose (m)
            elastic = -k_e[j] * own_actual
            torque[j] = elastic + k_e[j] * lag * dyn - friction * math.tanh(rate / 1e-3)
        s.played_d, s.w_dot, s.w, s.last_d = played, w_dot, w, list(d)
        self._last = (torque, w, w_dot)
        self._output = None
        return torque

    @property
    def w(self) -> list[float]:
        """The present configuration, row-major (section, axis) floats (a copy)."""
        return list(self._state.w)

    def last_output(self) -> ArmPhysicsOutput:
        """Shape, rates, reel torques and tendon tensions of the last step (built once, on demand)."""
        if self._output is None:
            self._output = self._build_output(*self._last)
        return self._output

    def _build_output(self, torque: list[float], w: list[float], w_dot: list[float]) -> ArmPhysicsOutput:
        p = self.params
        n = p.spacer_disks_per_section
        tension: list[list[float]] = []
        for i in range(3):
            half = math.hypot(w[2 * i], w[2 * i + 1]) / (2 * n)
            sinc = math.sin(half) / half if half > 1e-9 else 1.0
            pre = p.pretension_n - 0.5 * p.tendon_stiffness_n_per_m * (2.0 * p.section_length_m[i] * (1.0 - sinc))
            for j in (2 * i, 2 * i + 1):
                delta = abs(torque[j] / p.reel_radius_m) / 2.0
                tension.append([pre + delta, pre - delta])
        t = np.array(tension)
        return ArmPhysicsOutput(
            shape=ArmConfiguration(np.array(w).reshape(3, 2)),
            shape_rate=np.array(w_dot).reshape(3, 2),
            reel_torque_nm=np.array(torque),
            tendon_tension_n=np.maximum(t, 0.0),
            slack=t <= 0.0,
        )
