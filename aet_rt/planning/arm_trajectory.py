"""Arm shape trajectories in motor space D (mm), where the speed limits are box limits.

Moves between shapes are rest-to-rest minimum-jerk quintics per motor, all motors of a move sharing one duration.
A rest-to-rest quintic over Δ in T peaks at 15/8·|Δ|/T (mid-move), so the duration is chosen from the largest motor
displacement: T = 15/8·max|ΔD| / (margin·v_max). Each motor moves monotonically between waypoints and the motor map
is affine, so a move whose end shapes respect the bending disks and the travel range stays inside them throughout
(the disks are convex).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from aet_rt.kinematics.model import MM_PER_M, ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.planning.errors import PlanningInputError
from aet_rt.planning.min_jerk import FloatArray, Quintic, as_points, rest_to_rest_peak_speed
from aet_rt.planning.minco import MincoTrajectory

PEAK_SPEED_FACTOR = 15.0 / 8.0


def move_duration(
    delta_mm: ArrayLike, speed_limit_mm_s: float, margin: float = 0.9, min_duration_s: float = 0.2
) -> float:
    """Shortest rest-to-rest quintic duration keeping every motor under ``margin``·speed limit."""
    if not (speed_limit_mm_s > 0.0 and 0.0 < margin <= 1.0 and min_duration_s > 0.0):
        raise PlanningInputError("limits", "speed limit > 0, 0 < margin ≤ 1 and min_duration > 0 required")
    worst = float(np.abs(as_points(delta_mm, "delta_mm")).max())
    return max(min_duration_s, PEAK_SPEED_FACTOR * worst / (margin * speed_limit_mm_s))


@dataclass(frozen=True, slots=True)
class MotorTrajectory:
    """Rest-to-rest moves through motor waypoints (K, 6) mm with K − 1 durations."""

    waypoints_mm: FloatArray
    trajectory: MincoTrajectory

    @property
    def duration(self) -> float:
        return self.trajectory.total_duration

    @property
    def peak_speed_mm_s(self) -> FloatArray:
        """Analytic peak speed of each motor in each move, (K − 1, 6)."""
        delta = np.diff(self.waypoints_mm, axis=0)
        return rest_to_rest_peak_speed(delta, 1.0) / self.trajectory.durations[:, None]

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """D (mm), Ḋ (mm/s), D̈ (mm/s²) at times t, each (…, 6); held at the ends outside [0, duration]."""
        D, Dd, Ddd = (self.trajectory.evaluate(t, k) for k in range(3))
        return D, Dd, Ddd

    def shapes(self, model: ArmModel, t: ArrayLike) -> ArmConfiguration:
        """Arm shapes along the trajectory through the calibrated motor map."""
        D = self.trajectory.evaluate(t).reshape(-1, 6)
        return model.shape_from_motors(D)


def plan_motor_moves(
    waypoints_mm: ArrayLike,
    speed_limit_mm_s: float,
    *,
    travel_limit_mm: float | None = None,
    margin: float = 0.9,
    min_duration_s: float = 0.2,
    dwell_s: float = 0.0,
) -> MotorTrajectory:
    """Rest-to-rest moves between motor waypoints (K, 6), optionally dwelling ``dwell_s`` at each interior one."""
    W = as_points(waypoints_mm, "waypoints_mm", 2)
    if W.shape[0] < 2 or W.shape[1] != 6:
        raise PlanningInputError("waypoints_mm", f"need at least two rows of six motor values, got {W.shape}")
    if travel_limit_mm is not None and np.abs(W).max() > travel_limit_mm:
        raise PlanningInputError("waypoints_mm", f"a motor exceeds its travel limit of {travel_limit_mm} mm")
    if dwell_s < 0.0:
        raise PlanningInputError("dwell_s", "must be ≥ 0")
    pts, durations = [W[0]], []
    for i in range(1, W.shape[0]):
        durations.append(move_duration(W[i] - W[i - 1], speed_limit_mm_s, margin, min_duration_s))
        pts.append(W[i])
        if dwell_s > 0.0 and i < W.shape[0] - 1:
            durations.append(dwell_s)
            pts.append(W[i])
    P = np.asarray(pts)
    T = np.asarray(durations)
    coeffs = np.stack([Quintic.from_boundary(P[i], P[i + 1], float(T[i])).coeffs for i in range(len(T))])
    return MotorTrajectory(P, MincoTrajectory(coeffs, T))


def _shape_array(shape: ArmConfiguration | FloatArray) -> FloatArray:
    w = shape.w if isinstance(shape, ArmConfiguration) else np.asarray(shape, dtype=np.float64).reshape(3, 2)
    return np.asarray(w, dtype=np.float64)


def plan_shape_moves(
    model: ArmModel,
    shapes: Sequence[ArmConfiguration | FloatArray],
    *,
    margin: float = 0.9,
    min_duration_s: float = 0.2,
    dwell_s: float = 0.0,
) -> MotorTrajectory:
    """Rest-to-rest moves through arm shapes; refuses shapes outside the bending or travel limits."""
    if len(shapes) < 2:
        raise PlanningInputError("shapes", "need at least two shapes")
    w = np.stack([_shape_array(s) for s in shapes])
    for i, wi in enumerate(w):
        report = model.check_limits(ArmConfiguration(wi))
        if not (np.all(report.bending_ok) and np.all(report.travel_ok)):
            raise PlanningInputError("shapes", f"shape {i}: " + "; ".join(report.violations()))
    g = model.geometry
    return plan_motor_moves(
        model.motors_from_shape(ArmConfiguration(w)),
        g.speed_limit_m_s * MM_PER_M,
        margin=margin,
        min_duration_s=min_duration_s,
        dwell_s=dwell_s,
    )


def section_swing(
    model: ArmModel,
    section: int,
    amplitude_rad: float,
    *,
    beta_rad: float = 0.0,
    cycles: int = 2,
    base: ArmConfiguration | FloatArray | None = None,
    margin: float = 0.9,
    dwell_s: float = 0.5,
    one_sided: bool = False,
) -> MotorTrajectory:
    """One section (0-based) swung through ±``amplitude_rad`` in the plane β, from and back to ``base``.

    Like the paper's hover experiment and the authors' in-flight configuration-controller log (file 14, where α
    ramps between 0 and 80–137° and back: ``one_sided``, strokes between the base shape and +amplitude). The other
    sections hold their shape; each stroke is a speed-limited rest-to-rest move with a dwell at its ends.
    """
    if section not in (0, 1, 2) or cycles < 1:
        raise PlanningInputError("section/cycles", "section must be 0, 1 or 2 and cycles ≥ 1")
    amax = float(model.geometry.alpha_max_rad[section])
    if not 0.0 < amplitude_rad <= amax:
        raise PlanningInputError("amplitude_rad", f"must be in (0, {amax:.3f}] rad for section {section}")
    w0 = np.zeros((3, 2)) if base is None else _shape_array(base)
    direction = np.array([-np.cos(beta_rad), np.sin(beta_rad)])
    strokes = [w0]
    for _ in range(cycles):
        for sign in (1.0, -1.0):
            w = w0.copy()
            if sign > 0 or not one_sided:
                w[section] = sign * amplitude_rad * direction
            strokes.append(w)
    if not one_sided:
        strokes.append(w0)
    return plan_shape_moves(model, strokes, margin=margin, dwell_s=dwell_s)
