"""UAV velocity/position Kalman filter: world-frame acceleration predicts, LiDAR-inertial odometry corrects.

The input is the world-frame acceleration ^I a = R a_meas − g e_z (KINEMATICS.md §10: the specific force
rotated to the world, gravity removed), held constant over each prediction interval. Odometry (200 Hz, position
and velocity) arrives late: its timestamp is older than the filter's time. The filter keeps a short ring of
(time, state, covariance, input) per prediction, rewinds to the measurement time, applies the update there and
re-propagates the stored inputs, which gives exactly the result of processing it on time. No odometry for
longer than ``odometry_timeout`` is flagged as a loss (the filter keeps predicting, with growing covariance).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from aet_rt.estimation import _checks
from aet_rt.estimation.attitude import CHI2_999
from aet_rt.estimation.errors import EstimatorInputError, EstimatorTimeError
from aet_rt.kinematics.so3 import FloatArray

E_Z = np.array([0.0, 0.0, 1.0])


def world_acceleration(rotation: ArrayLike, accel_body: ArrayLike, gravity: float = 9.80665) -> FloatArray:
    """^I a = R a_meas − g e_z, with R the body → world rotation and a_meas the accelerometer's specific force."""
    R = np.asarray(rotation, dtype=np.float64)
    if R.shape != (3, 3) or not math.isfinite(float(R.sum())):  # one reduction, as _checks.vector
        raise EstimatorInputError("rotation", rotation, "must be a finite 3×3 matrix")
    a = _checks.vector("accel_body", accel_body, 3)
    out: FloatArray = R @ a
    out[2] -= gravity  # = R a − g e_z exactly (x − 0·g is x), without two more temporaries
    return out


@dataclass(frozen=True, slots=True)
class VelocityKfConfig:
    accel_noise: float = 0.3  # m/s²/√Hz, white acceleration noise of the input
    odometry_position_noise: float = 0.02  # m
    odometry_velocity_noise: float = 0.05  # m/s
    odometry_timeout: float = 0.05  # s without odometry → loss flagged (10 frames at 200 Hz)
    history: float = 0.3  # s of history kept for delayed measurements
    gate_chi2: float = CHI2_999[6]
    max_consecutive_rejections: int = 20
    initial_position_sigma: float = 1.0
    initial_velocity_sigma: float = 1.0


@dataclass(slots=True)
class VelocityKfStats:
    predictions: int = 0
    accepted: int = 0
    rejected: int = 0
    consecutive_rejections: int = 0
    delayed: int = 0
    too_old: int = 0
    from_future: int = 0
    losses: int = 0
    last_delay: float = field(default=0.0)


@dataclass(frozen=True, slots=True)
class VelocityKfHealth:
    healthy: bool
    odometry_lost: bool
    reasons: tuple[str, ...]


class VelocityKf:
    """State (p, v) in the world frame; ``predict`` at the IMU rate, ``update_odometry`` whenever a frame arrives."""

    def __init__(self, config: VelocityKfConfig | None = None, position0: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self.config = cfg = config or VelocityKfConfig()
        self.x = np.concatenate([_checks.vector("position0", position0, 3), np.zeros(3)])
        self.P = np.diag([cfg.initial_position_sigma**2] * 3 + [cfg.initial_velocity_sigma**2] * 3)
        self.t: float | None = None
        self.stats = VelocityKfStats()
        self.last_odometry_t: float | None = None
        self._lost = False
        # ring: (t0, x at t0, P at t0, input applied from t0 to the next entry's t0 / self.t)
        self._times: deque[float] = deque()
        self._ring: deque[tuple[FloatArray, FloatArray, FloatArray]] = deque()
        r = np.array([cfg.odometry_position_noise**2] * 3 + [cfg.odometry_velocity_noise**2] * 3)
        self._R = np.diag(r)
        self._models: dict[float, tuple[FloatArray, FloatArray, FloatArray]] = {}

    def _model(self, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(F, Q, B) of a step dt: constant acceleration input, white acceleration noise (cached: dt repeats on
        the virtual clock; on the real clock it jitters, so a miss must be cheap: literal matrices, not np.block)."""
        cached = self._models.get(dt)
        if cached is not None:
            return cached
        q = self.config.accel_noise**2
        a, b, c, h = q * (dt**3 / 3.0), q * (dt**2 / 2.0), q * dt, 0.5 * dt * dt
        F = np.array(((1.0, 0.0, 0.0, dt, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0, dt, 0.0), (0.0, 0.0, 1.0, 0.0, 0.0, dt),
                      (0.0, 0.0, 0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)))
        Q = np.array(((a, 0.0, 0.0, b, 0.0, 0.0), (0.0, a, 0.0, 0.0, b, 0.0), (0.0, 0.0, a, 0.0, 0.0, b),
                      (b, 0.0, 0.0, c, 0.0, 0.0), (0.0, b, 0.0, 0.0, c, 0.0), (0.0, 0.0, b, 0.0, 0.0, c)))
        B = np.array(((h, 0.0, 0.0), (0.0, h, 0.0), (0.0, 0.0, h), (dt, 0.0, 0.0), (0.0, dt, 0.0), (0.0, 0.0, dt)))
        if len(self._models) > 16:
            self._models.clear()
        self._models[dt] = (F, Q, B)
        return F, Q, B

    def _propagate(self, x: FloatArray, P: FloatArray, a: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        if dt <= 0.0:
            return x, P
        F, Q, B = self._model(dt)
        # filterpy.kalman.predict(x, P, F, Q, a, B) inlined (its alpha² = 1 factor dropped): same dots, same order
        return np.dot(F, x) + np.dot(B, a), np.dot(np.dot(F, P), F.T) + Q

    def predict(self, t: float, accel_world: ArrayLike) -> None:
        """Propagate to ``t`` with the world-frame acceleration (gravity removed) held since the last call."""
        a = _checks.vector("accel_world", accel_world, 3)
        t = _checks.scalar("t", t)
        if self.t is None:
            self.t = t
            return
        if t < self.t:
            raise EstimatorTimeError("t", t, self.t)
        if t == self.t:
            return
        self._times.append(self.t)
        self._ring.append((self.x, self.P, a))
        horizon = t - self.config.history
        while self._times and self._times[0] < horizon:
            self._times.popleft()
            self._ring.popleft()
        self.x, self.P = self._propagate(self.x, self.P, a, t - self.t)
        self.t = t
        self.stats.predictions += 1
        self._check_loss()

    def update_odometry(self, t_meas: float, position: ArrayLike, velocity: ArrayLike) -> bool:
        """Fuse an odometry frame stamped ``t_meas`` (may be older than the filter time). Returns acceptance."""
        p = _checks.vector("position", position, 3)
        v = _checks.vector("velocity", velocity, 3)
        t_meas = _checks.scalar("t_meas", t_meas)
        z = np.concatenate([p, v])
        if self.t is None:
            self.t = t_meas
        now = self.t
        if self.last_odometry_t is None or t_meas > self.last_odometry_t:
            self.last_odometry_t = t_meas
        self._check_loss()
        if t_meas >= now:
            self.stats.from_future += t_meas > now
            return self._update_now(z)
        if not self._times or t_meas < self._times[0]:
            self.stats.too_old += 1
            return False
        self.stats.delayed += 1
        self.stats.last_delay = now - t_meas
        return self._update_in_past(t_meas, now, z)

    def _innovate(self, x: FloatArray, P: FloatArray, z: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """Gated update (H = I); None when rejected."""
        y = z - x
        S = P + self._R
        S_inv = np.linalg.inv(S)
        d2 = float(y @ S_inv @ y)
        st = self.stats
        if not d2 <= self.config.gate_chi2:
            st.rejected += 1
            st.consecutive_rejections += 1
            return None
        K = P @ S_inv
        P_new = P - K @ P
        st.accepted += 1
        st.consecutive_rejections = 0
        return x + K @ y, 0.5 * (P_new + P_new.T)

    def _update_now(self, z: FloatArray) -> bool:
        out = self._innovate(self.x, self.P, z)
        if out is None:
            return False
        self.x, self.P = out
        return True

    def _update_in_past(self, t_meas: float, now: float, z: FloatArray) -> bool:
        times = list(self._times)
        k = bisect.bisect_right(times, t_meas) - 1
        ends = [*times[1:], now]
        x, P, a = self._ring[k]
        x, P = self._propagate(x, P, a, t_meas - times[k])
        out = self._innovate(x, P, z)
        if out is None:
            return False
        x, P = self._propagate(*out, a, ends[k] - t_meas)
        for j in range(k + 1, len(times)):
            a_j = self._ring[j][2]
            self._ring[j] = (x, P, a_j)
            x, P = self._propagate(x, P, a_j, ends[j] - times[j])
        self.x, self.P = x, P
        return True

    def _check_loss(self) -> None:
        lost = self.odometry_lost
        if lost and not self._lost and self.last_odometry_t is not None:
            self.stats.losses += 1
        self._lost = lost

    @property
    def odometry_lost(self) -> bool:
        if self.t is None:
            return False
        last = self.last_odometry_t
        return last is None or self.t - last > self.config.odometry_timeout

    @property
    def position(self) -> FloatArray:
        return self.x[:3].copy()

    @property
    def velocity(self) -> FloatArray:
        return self.x[3:].copy()

    @property
    def health(self) -> VelocityKfHealth:
        reasons = []
        if not (np.isfinite(self.x).all() and np.isfinite(self.P).all()):
            reasons.append("not finite")
        lost = self.odometry_lost
        if lost:
            reasons.append("odometry lost")
        if self.stats.consecutive_rejections >= self.config.max_consecutive_rejections:
            reasons.append("consecutive rejections")
        return VelocityKfHealth(not reasons, lost, tuple(reasons))

    def position_sigma(self) -> float:
        return math.sqrt(max(float(np.trace(self.P[:3, :3])), 0.0))
