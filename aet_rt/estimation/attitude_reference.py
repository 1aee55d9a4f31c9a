"""The attitude EKF on filterpy's ``ExtendedKalmanFilter``: the reference the numpy hot path is checked against.

Same model (:mod:`aet_rt.estimation.attitude_model`), same gating; filterpy does the covariance algebra (Joseph
form). Used by tests and ``tools/bench/estimation.py``; too slow for the 1 kHz loop (see the benchmark).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numpy.typing import ArrayLike

from aet_rt.estimation import attitude_model as model
from aet_rt.estimation.attitude import AttitudeEkfConfig
from aet_rt.kinematics.so3 import FloatArray


class _QuaternionEkf(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF with the nonlinear quaternion propagation in place of x = F x."""

    def __init__(self) -> None:
        super().__init__(dim_x=7, dim_z=3)
        self.next_x: FloatArray = np.zeros(7)

    def predict_x(self, u: object = 0) -> None:
        self.x = self.next_x


class FilterpyAttitudeEkf:
    """Reference implementation; ``step`` / ``predict`` / ``update_accel`` mirror :class:`AttitudeEkf`."""

    def __init__(self, config: AttitudeEkfConfig | None = None, q0: ArrayLike = (1.0, 0.0, 0.0, 0.0)) -> None:
        self.config = cfg = config or AttitudeEkfConfig()
        self.ekf = _QuaternionEkf()
        q = np.asarray(q0, dtype=np.float64)
        self.ekf.x = np.concatenate([q / np.linalg.norm(q), np.zeros(3)])
        P = np.zeros((7, 7))
        P[:4, :4] = 0.25 * cfg.initial_attitude_sigma**2 * (np.eye(4) - np.outer(self.ekf.x[:4], self.ekf.x[:4]))
        P[4:, 4:] = cfg.initial_bias_sigma**2 * np.eye(3)
        self.ekf.P = P
        self.ekf.R = cfg.accel_direction_noise**2 * np.eye(3)
        self.t: float | None = None
        self.rejected = 0

    @property
    def x(self) -> FloatArray:
        out: FloatArray = self.ekf.x
        return out

    @property
    def P(self) -> FloatArray:
        out: FloatArray = self.ekf.P
        return out

    def predict(self, t: float, gyro: ArrayLike) -> None:
        if self.t is None:
            self.t = t
            return
        dt = t - self.t
        self.t = t
        if dt <= 0.0:
            return
        cfg = self.config
        x_next, F = model.transition(self.ekf.x, np.asarray(gyro, dtype=np.float64), dt)
        self.ekf.F = F
        self.ekf.Q = model.process_noise(self.ekf.x[:4], dt, cfg.gyro_noise, cfg.gyro_bias_walk)
        self.ekf.next_x = x_next
        self.ekf.predict()

    def update_accel(self, accel: ArrayLike) -> bool:
        a = np.asarray(accel, dtype=np.float64)
        norm = float(np.linalg.norm(a))
        if abs(norm / self.config.gravity - 1.0) > self.config.accel_dynamic_tolerance:
            return False
        z = a / norm
        H = model.gravity_H(self.ekf.x)
        S = H @ self.ekf.P @ H.T + self.ekf.R
        y = z - model.gravity_h(self.ekf.x)
        if float(y @ np.linalg.solve(S, y)) > self.config.gate_chi2_3:
            self.rejected += 1
            return False
        self.ekf.update(z, model.gravity_H, model.gravity_h)
        self.ekf.x = np.concatenate([self.ekf.x[:4] / np.linalg.norm(self.ekf.x[:4]), self.ekf.x[4:]])
        return True

    def step(self, t: float, gyro: ArrayLike, accel: ArrayLike) -> bool:
        self.predict(t, gyro)
        return self.update_accel(accel)
