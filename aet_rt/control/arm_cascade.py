"""The arm's control cascade of docs/control-and-planning.md, per motor, in motor coordinates (SI: m, N·m, m/s).

100 Hz configuration loop: desired shape → desired cumulative motor displacements D_d (with limits).
200 Hz tension loop: length error e = D_d − D → reel-torque set-point τ_d = sat(K_l·e + τ_ff), with a
minimum-tension floor that keeps a loaded pair taut, and never beyond the tendon tension limit.
500 Hz speed loop: torque error → motor speed, PI with anti-windup, speed and acceleration limits; holds the
last safe command while a servo's reply is stale.

Torques are the reel's *drive* effort: positive pulls the r/p tendon (positive D). The servos report the load
opposing the reel (negative while holding a pull, as in the authors' logs), so the driver negates it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aet_rt.kinematics.numpy_twins import clip_float
from aet_rt.kinematics.shape import ArmConfiguration

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
N_MOTORS = 6


@dataclass(frozen=True, slots=True)
class CascadeGains:
    length_gain_nm_per_m: float = 20.0  # K_l: 1 mm of error asks 0.02 N·m (≈ 0.2 kg·cm)
    length_integral_per_s: float = 0.5  # K_l·this integrates the length error: no droop under a holding load
    integral_zone_m: float = 0.003  # integrate only this close to the set-point: no wind-up while slew-limited
    torque_p_m_s_per_nm: float = 0.7  # K_τP: with K_l + load stiffness ≈ 22 N·m/m, ζ ≈ 0.8, ω ≈ 9.4 rad/s
    torque_i_m_s2_per_nm: float = 4.0  # K_τI
    tension_limit_nm: float = 0.098  # ≈ 1 kg·cm of reel torque: never exceeded
    tension_floor_nm: float = 0.006  # minimum drive kept on a loaded pair so its tendon never goes slack
    speed_limit_m_s: float = 0.02
    accel_limit_m_s2: float = 0.2
    stale_hold_cycles: int = 25  # after this many stale cycles in a row, a motor's command decays to zero


@dataclass(frozen=True, slots=True)
class MotorLimits:
    travel_m: float = 0.06
    alpha_max_rad: tuple[float, float, float] = (1.8326, 2.0944, 2.3038)  # 105°, 120°, 132°
    speed_m_s: float | None = None  # set: D_d never asks a motor to move faster (needs update()'s dt)


class ConfigurationController:
    """Desired shape → desired motor displacements (m), projecting onto the bending, travel and speed limits.

    A distal section's motors carry the proximal sections' displacements too (cumulative map). Clipping D per
    motor would leave the distal motors computed for a proximal bend that is not reached, so the distal section
    would take up the difference (the proximal error re-appearing there, of either sign). Instead, proximal
    first, a section whose own motor pair would overrun its travel (or, with a speed limit, its reach in one
    period) has its own bend moved only part of the way — towards the straight arm for travel, along the step
    from the previous command for speed, keeping β — and the distal motors are computed from that reduced
    shape, so distal sections stay on their own targets whenever they can.
    """

    def __init__(self, motors_from_shape: Callable[[ArmConfiguration], FloatArray], limits: MotorLimits) -> None:
        self._motors_from_shape = motors_from_shape
        self._limits = limits
        self._last: tuple[FloatArray, FloatArray] | None = None  # (w, D_d) of the previous command

    def reset(self) -> None:
        """Forget the previous command (the next one is not rate limited)."""
        self._last = None

    def limit_shape(self, shape: ArmConfiguration) -> tuple[ArmConfiguration, bool]:
        w = np.array(shape.w, dtype=np.float64)
        alpha = np.hypot(w[:, 0], w[:, 1])
        amax = np.asarray(self._limits.alpha_max_rad)
        scale = np.where(alpha > amax, amax / np.maximum(alpha, 1e-12), 1.0)
        return ArmConfiguration(w * scale[:, None]), bool((scale < 1.0).any())

    def update(self, desired: ArmConfiguration, dt: float | None = None) -> tuple[FloatArray, bool]:
        """Return (D_d (6,) m, limited) — ``limited`` when a bending, travel or speed limit held the target back.

        ``dt`` (s since the previous call) enables the speed limit; without it only the travel is enforced."""
        shape, limited = self.limit_shape(desired)
        travel = self._limits.travel_m
        lo, hi = np.full(N_MOTORS, -travel), np.full(N_MOTORS, travel)
        w = np.array(shape.w, dtype=np.float64)
        anchor = np.zeros_like(w)
        speed = self._limits.speed_m_s
        if speed is not None and dt is not None and dt > 0.0 and self._last is not None:
            anchor, last_d = self._last
            lo, hi = np.maximum(lo, last_d - speed * dt), np.minimum(hi, last_d + speed * dt)
        w, held = self._project(w, anchor, lo, hi)
        d = self._motors(ArmConfiguration(w))
        clipped = d.clip(lo, hi)  # only where a proximal share alone already overruns
        self._last = (w, clipped)
        return clipped, limited or held or bool((clipped != d).any())

    def limit_travel(self, shape: ArmConfiguration) -> tuple[ArmConfiguration, bool]:
        """The travel projection alone: each overrunning section's bend shrunk towards straight, proximal first."""
        travel = self._limits.travel_m
        w = np.array(shape.w, dtype=np.float64)
        projected, limited = self._project(w, np.zeros_like(w), np.full(N_MOTORS, -travel), np.full(N_MOTORS, travel))
        return ArmConfiguration(projected), limited

    def _project(self, w: FloatArray, anchor: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, bool]:
        d = self._motors(ArmConfiguration(w))
        if np.all((d >= lo) & (d <= hi)):
            return w, False
        w = w.copy()
        limited = False
        for i in range(w.shape[0]):
            pair = slice(2 * i, 2 * i + 2)
            full = d[pair] if not limited else self._motors(ArmConfiguration(w))[pair]
            if np.all((full >= lo[pair]) & (full <= hi[pair])):
                continue
            at_anchor = w.copy()
            at_anchor[i] = anchor[i]
            base = self._motors(ArmConfiguration(at_anchor))[pair]
            s = _largest_fitting_scale(base, full - base, lo[pair], hi[pair])
            w[i] = anchor[i] + s * (w[i] - anchor[i])
            limited = True
        return w, limited

    def _motors(self, shape: ArmConfiguration) -> FloatArray:
        return np.asarray(self._motors_from_shape(shape), dtype=np.float64).reshape(N_MOTORS)


def _largest_fitting_scale(base: FloatArray, slope: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    """Largest s ∈ [0, 1] with lo ≤ base + s·slope ≤ hi for every element (0 when base alone is outside)."""
    s = 1.0
    for b, k, low, high in zip(base.tolist(), slope.tolist(), lo.tolist(), hi.tolist(), strict=True):
        if not low <= b <= high:
            return 0.0
        if b + k > high:
            s = min(s, (high - b) / k)
        elif b + k < low:
            s = min(s, (low - b) / k)
    return max(0.0, s)


@dataclass(frozen=True, slots=True)
class TensionCommand:
    torque_sp_nm: FloatArray  # (6,)
    saturated: BoolArray
    floor_active: BoolArray


class TensionLoop:
    """Length error → reel-torque set-point with feed-forward of the expected holding load.

    Per motor on Python floats, numpy's element-wise arithmetic in the same order (bit for bit the array form,
    without numpy's per-call overhead at 200 Hz).
    """

    def __init__(self, gains: CascadeGains, holding_load: Callable[[FloatArray], FloatArray] | None = None) -> None:
        self.gains = gains
        self._holding_load = holding_load
        self._integral = [0.0] * N_MOTORS  # N·m: the integral term's torque

    def reset(self) -> None:
        self._integral = [0.0] * N_MOTORS

    def update(self, d_desired_m: ArrayLike, d_measured_m: ArrayLike, dt: float = 0.0) -> TensionCommand:
        g = self.gains
        desired, measured = _floats6(d_desired_m), _floats6(d_measured_m)
        ff = _floats6(self._holding_load(np.array(desired))) if self._holding_load else [0.0] * N_MOTORS
        integrate = dt > 0.0 and g.length_integral_per_s > 0.0
        gain, limit, floor_nm = g.length_gain_nm_per_m, g.tension_limit_nm, g.tension_floor_nm
        i_gain = gain * g.length_integral_per_s
        torque, saturated, floor_active = [], [], []
        for k in range(N_MOTORS):
            error, ff_k, integral = desired[k] - measured[k], ff[k], self._integral[k]
            proportional = gain * error + ff_k
            # Keep a loaded pair taut: while the holding load is above the floor, the drive never drops below it.
            loaded, ff_sign = abs(ff_k) > floor_nm, _sign(ff_k)
            if integrate:
                # Integrate only while the output is inside the tension limit and above the floor (or unwinding).
                candidate = integral + i_gain * error * dt
                trial = proportional + candidate
                inside = (abs(trial) <= limit and not _below_floor(trial, loaded, ff_sign, floor_nm)
                          and abs(error) < g.integral_zone_m)
                if inside or _sign(error) != _sign(integral):
                    integral = candidate
                integral = self._integral[k] = clip_float(integral, -limit, limit)
            raw = proportional + integral
            below = _below_floor(raw, loaded, ff_sign, floor_nm)
            if below:
                raw = ff_sign * floor_nm
            torque.append(clip_float(raw, -limit, limit))
            saturated.append(abs(raw) > limit)
            floor_active.append(below)
        return TensionCommand(np.array(torque), np.array(saturated), np.array(floor_active))


def _sign(x: float) -> float:
    """``np.sign`` of one float: ±1.0, 0.0 for either zero, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0 if x == 0.0 else x


def _below_floor(raw: float, loaded: bool, ff_sign: float, floor_nm: float) -> bool:
    return loaded and _sign(raw) * ff_sign * abs(raw) < floor_nm


class SpeedLoop:
    """Torque error → motor speed (m/s of tendon), PI with conditional-integration anti-windup.

    Six motors, each on its own: the arithmetic is numpy's element-wise form of it, done on Python floats in the
    same order (bit for bit the array form's result, without numpy's per-call overhead at 500 Hz).
    """

    def __init__(self, gains: CascadeGains) -> None:
        self.gains = gains
        self._integral = [0.0] * N_MOTORS
        self._last_command = [0.0] * N_MOTORS
        self._stale_cycles = [0] * N_MOTORS

    @property
    def last_command(self) -> FloatArray:
        return np.array(self._last_command)

    def reset(self) -> None:
        self._integral = [0.0] * N_MOTORS
        self._last_command = [0.0] * N_MOTORS
        self._stale_cycles = [0] * N_MOTORS

    def update(
        self, torque_sp_nm: ArrayLike, torque_meas_nm: ArrayLike, stale: ArrayLike, dt: float
    ) -> FloatArray:
        g = self.gains
        setpoints = _floats6(torque_sp_nm)
        measured = _floats6(torque_meas_nm)
        if not all(map(math.isfinite, measured)):
            measured = np.nan_to_num(np.array(measured)).tolist()
        stale_flags = np.asarray(stale, dtype=bool).tolist()
        p_gain, i_gain, limit = g.torque_p_m_s_per_nm, g.torque_i_m_s2_per_nm, g.speed_limit_m_s
        step = g.accel_limit_m_s2 * dt
        commands = []
        for k in range(N_MOTORS):
            stale_k, last = stale_flags[k], self._last_command[k]
            cycles = self._stale_cycles[k] = self._stale_cycles[k] + 1 if stale_k else 0
            error = setpoints[k] - measured[k]
            integral = self._integral[k]
            candidate = integral + error * dt
            unsat = p_gain * error + i_gain * candidate
            # Integrate only where the output is not saturated in the direction the error pushes (anti-windup).
            winding = abs(unsat) > limit and ((unsat > 0.0 and error > 0.0) or (unsat < 0.0 and error < 0.0))
            if not (stale_k or winding):
                integral = self._integral[k] = candidate
            if stale_k:
                command = 0.0 if cycles > g.stale_hold_cycles else last
            else:
                command = clip_float(p_gain * error + i_gain * integral, -limit, limit)
            commands.append(clip_float(command, last - step, last + step))
        self._last_command = commands
        return np.array(commands)


def _floats6(values: ArrayLike) -> list[float]:
    out: list[float] = np.asarray(values, dtype=np.float64).tolist()
    if len(out) != N_MOTORS:
        raise ValueError(f"expected {N_MOTORS} values per motor, got {len(out)}")
    return out
