"""Attitude of one end disk: the WitMotion IMU fused with the motor-based shape estimate.

What a disk IMU's (pitch, roll) really fixes is the direction of gravity in the disk frame,
u = Rᵀe_z = (−sin p, sin r·cos p, cos r·cos p): yaw-free and the same on both Euler branches
(docs/arm-model.md#frames), so the filter's state is that unit vector. A complementary filter on the sphere:

* ``predict`` follows the model — with the disk's angular rate if known (u̇ = u × ω), else by the rotation that
  carries the previous model direction to the new one — and pulls gently towards the model direction;
* ``update_imu`` pulls towards the IMU's direction with a time constant (the crossover), after gating outliers
  by angle;
* an IMU silent for longer than ``stale_after`` is flagged stale and the filter converges to the model with a
  short time constant: the output is then the model's, and says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from aet_rt.estimation import checks
from aet_rt.estimation.errors import EstimatorInputError, EstimatorTimeError
from aet_rt.kinematics.so3 import FloatArray, angle_between, gravity_in_disk


@dataclass(frozen=True, slots=True)
class EndDiskFilterConfig:
    imu_time_constant: float = 0.05  # s: the estimate follows the IMU at low frequency …
    model_time_constant: float = 2.0  # s: … and the model (and rates) at high frequency
    fallback_time_constant: float = 0.05  # s: convergence to the model when the IMU is stale
    stale_after: float = 0.1  # s without an IMU sample (the IMUs stream at 50–200 Hz)
    gate_angle: float = math.radians(20.0)  # an IMU direction further than this from the estimate is an outlier …
    reacquire_after: int = 10  # … unless this many in a row disagree: then the estimate was wrong, re-acquire


@dataclass(slots=True)
class EndDiskStats:
    imu_accepted: int = 0
    imu_rejected: int = 0
    consecutive_rejections: int = 0
    reacquisitions: int = 0
    stale_episodes: int = 0


def _rotate_towards(u: FloatArray, target: FloatArray, fraction: float) -> FloatArray:
    """Rotate unit u by ``fraction`` of the angle to ``target`` about their common normal."""
    axis = np.cross(u, target)
    s = float(np.linalg.norm(axis))
    c = float(np.dot(u, target))
    angle = math.atan2(s, c)
    if s < 1e-12:
        return u  # aligned, or antipodal (no defined direction; the gate refuses such samples)
    k = axis / s
    phi = fraction * angle
    out: FloatArray = u * math.cos(phi) + np.cross(k, u) * math.sin(phi) + k * (np.dot(k, u) * (1 - math.cos(phi)))
    return out / np.linalg.norm(out)


def _unit(argument: str, value: ArrayLike) -> FloatArray:
    v = checks.vector(argument, value, 3)
    n = float(np.linalg.norm(v))
    if not 0.5 < n < 1.5:
        raise EstimatorInputError(argument, value, "must be a unit vector")
    out: FloatArray = v / n
    return out


class EndDiskFilter:
    """Gravity direction of one end disk. ``predict`` at the shape-estimation rate, ``update_imu`` per sample."""

    def __init__(self, config: EndDiskFilterConfig | None = None, u0: ArrayLike = (0.0, 0.0, -1.0)) -> None:
        self.config = config or EndDiskFilterConfig()
        self.u = _unit("u0", u0)
        self.t: float | None = None
        self.t_imu: float | None = None
        self._u_model_prev: FloatArray | None = None
        self._stale = True
        self.stats = EndDiskStats()

    def predict(self, t: float, u_model: ArrayLike, rate: ArrayLike | None = None) -> None:
        """Advance to ``t`` with the model's gravity direction and, if known, the disk rate (rad/s, disk frame)."""
        t = checks.scalar("t", t)
        target = _unit("u_model", u_model)
        omega = None if rate is None else checks.vector("rate", rate, 3)
        if self.t is None:
            self.t, self._u_model_prev = t, target
            if self.t_imu is None:
                self.u = target
            return
        dt = t - self.t
        if dt < 0.0:
            raise EstimatorTimeError("t", t, self.t)
        self.t = t
        if omega is not None:
            self.u = _rotate_by(self.u, omega * dt)
        elif self._u_model_prev is not None:
            self.u = _carry(self.u, self._u_model_prev, target)
        self._u_model_prev = target
        stale = self.imu_stale
        if stale and not self._stale:
            self.stats.stale_episodes += 1
        self._stale = stale
        tau = self.config.fallback_time_constant if stale else self.config.model_time_constant
        self.u = _rotate_towards(self.u, target, 1.0 - math.exp(-dt / tau))

    def update_imu(self, t_meas: float, pitch: float, roll: float) -> bool:
        """Fuse a WitMotion (pitch, roll) sample (rad, ZYX). Returns whether it was accepted."""
        p = checks.scalar("pitch", pitch)
        r = checks.scalar("roll", roll)
        return self.update_imu_direction(t_meas, gravity_in_disk(np.asarray(p), np.asarray(r)))

    def update_imu_direction(self, t_meas: float, u_imu: ArrayLike) -> bool:
        t_meas = checks.scalar("t_meas", t_meas)
        u = _unit("u_imu", u_imu)
        cfg = self.config
        st = self.stats
        if float(angle_between(self.u, u)) > cfg.gate_angle and not self._stale:
            st.imu_rejected += 1
            st.consecutive_rejections += 1
            if st.consecutive_rejections < cfg.reacquire_after:
                return False
            st.reacquisitions += 1
            self.u = u
        else:
            since = cfg.stale_after if self.t_imu is None else min(max(t_meas - self.t_imu, 0.0), cfg.stale_after)
            gain = 1.0 if self._stale else 1.0 - math.exp(-since / cfg.imu_time_constant)
            self.u = _rotate_towards(self.u, u, gain)
        st.consecutive_rejections = 0
        st.imu_accepted += 1
        if self.t_imu is None or t_meas > self.t_imu:
            self.t_imu = t_meas
        self._stale = self.imu_stale
        return True

    @property
    def imu_stale(self) -> bool:
        if self.t_imu is None:
            return True
        now = self.t if self.t is not None else self.t_imu
        return now - self.t_imu > self.config.stale_after

    @property
    def pitch_roll(self) -> tuple[float, float]:
        """(pitch, roll) in rad, the WitMotion ZYX convention (pitch within ±π/2)."""
        ux, uy, uz = self.u.tolist()
        return math.asin(max(-1.0, min(1.0, -ux))), math.atan2(uy, uz)

    @property
    def source(self) -> str:
        return "model" if self.imu_stale else "imu+model"


def _rotate_by(u: FloatArray, rotation_vector: FloatArray) -> FloatArray:
    """u as seen after the disk turns by ``rotation_vector`` (disk frame): u ← exp(−[θ]×) u."""
    theta = float(np.linalg.norm(rotation_vector))
    if theta < 1e-12:
        return u
    k = rotation_vector / theta
    c, s = math.cos(theta), math.sin(theta)
    out: FloatArray = u * c - np.cross(k, u) * s + k * (np.dot(k, u) * (1 - c))
    return out / np.linalg.norm(out)


def _carry(u: FloatArray, before: FloatArray, after: FloatArray) -> FloatArray:
    """Apply to u the smallest rotation that takes ``before`` to ``after`` (the model's motion over one step)."""
    axis = np.cross(before, after)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        return u
    angle = math.atan2(s, float(np.dot(before, after)))
    return _rotate_by(u, -angle * axis / s)
