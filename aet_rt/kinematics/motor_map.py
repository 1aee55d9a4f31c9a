"""The calibrated linear map between the six motor readings D and the arm configuration w (docs/arm-model.md#motor-map).

w = −M·(D − D0): G 6×6 block-lower-bidiagonal plus the distal drag (see :mod:`aet_rt.config.calibration`). D is
in mm at the edge (the logs' and the servos' unit) and in metres inside; w in rad. :class:`MotorMapFilter` adds the
calibrated backlash and lag per motor and the bend hysteresis per section for 500 Hz use; :func:`shape_from_log` is
its batch twin for logs.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from aet_rt.config.calibration import ArmCalibration
from aet_rt.kinematics.calibration_errors import KinematicsInputError
from aet_rt.kinematics.shape import N_SECTIONS, ArmConfiguration

FloatArray = NDArray[np.float64]

N_MOTORS = 2 * N_SECTIONS
MM = 1e-3


def _rot2(angle: float) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _radii(radii_m: float | Sequence[float]) -> tuple[float, float, float]:
    r = np.broadcast_to(np.asarray(radii_m, dtype=np.float64), (N_SECTIONS,))
    if not np.all(np.isfinite(r)) or np.any(r <= 0.0):
        raise KinematicsInputError("radii_m", f"must be positive and finite, got {r.tolist()}")
    return (float(r[0]), float(r[1]), float(r[2]))


def gain_matrix(cal: ArmCalibration, radii_m: float | Sequence[float]) -> FloatArray:
    """G (rad/m) of w = −G·(D − D0), block-lower-bidiagonal."""
    radii = _radii(radii_m)
    psi = np.radians(cal.base_yaw_deg)
    G = np.zeros((N_MOTORS, N_MOTORS))
    prev_axes: FloatArray | None = None  # Q(θ_{i−1})·S_{i−1}: previous motor axes in the base disk
    for i, sec in enumerate(cal.sections):
        S = np.diag([float(m.sign) for m in sec.motors])
        r = [m.effective_radius_mm * MM if m.effective_radius_mm is not None else radii[i] for m in sec.motors]
        K = np.diag([1.0 / r[0], 1.0 / r[1]])
        Qt = _rot2(np.radians(sec.motor_axes_deg))
        own = _rot2(psi) @ Qt @ S @ K
        blk = slice(2 * i, 2 * i + 2)
        G[blk, blk] = own
        if prev_axes is not None:
            P = S @ Qt.T @ prev_axes  # previous section's reading in this section's motor axes
            C = np.diag([m.coupling for m in sec.motors])
            G[blk, 2 * i - 2 : 2 * i] = -own @ C @ P
        prev_axes = Qt @ S
    return G


def drag_matrix(cal: ArmCalibration) -> FloatArray:
    """I + K (6×6, block-upper-bidiagonal): w = (I + K)·w_map.

    Section i takes on drag_i of section i+1's bend term and section i+1 keeps the rest, so the distal disk's
    tilt (≈ the sum of the bends its tendons pass) is unchanged to first order: the tendon length constraint.
    """
    out = np.eye(N_MOTORS)
    for i in range(N_SECTIONS - 1):
        k = cal.sections[i].drag
        nxt = slice(2 * i + 2, 2 * i + 4)
        out[2 * i : 2 * i + 2, nxt] = k * np.eye(2)
        out[nxt, nxt] -= k * np.eye(2)
    return out


def offsets_m(cal: ArmCalibration) -> FloatArray:
    return np.array([m.offset_mm * MM for sec in cal.sections for m in sec.motors])


def check_motors(D_mm: object, argument: str = "D_mm") -> FloatArray:
    """D as float array (6,) or (N, 6), finite; else :class:`KinematicsInputError`."""
    try:
        D = np.asarray(D_mm, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise KinematicsInputError(argument, f"not numeric: {exc}") from None
    if D.ndim not in (1, 2) or D.shape[-1] != N_MOTORS:
        raise KinematicsInputError(argument, f"must have shape (6,) or (N, 6), got {D.shape}")
    if not np.all(np.isfinite(D)):
        raise KinematicsInputError(argument, "contains NaN or inf")
    return D


def total_map(cal: ArmCalibration, G: FloatArray) -> FloatArray:
    """M of w = −M·(D − D0): G with the distal drag applied to the mapped bends or to the own-tendon terms."""
    K = drag_matrix(cal) - np.eye(N_MOTORS)
    if cal.drag_from == "map":
        return G + K @ G
    own = np.zeros_like(G)
    for i in range(N_SECTIONS):
        blk = slice(2 * i, 2 * i + 2)
        own[blk, blk] = G[blk, blk]
    return G + K @ own


@dataclass(frozen=True, slots=True)
class MotorMap:
    """The linear map; ``G`` (rad/m) the block-lower motor map, ``M`` it with the drag, ``D0_m`` the offsets (m)."""

    G: FloatArray
    D0_m: FloatArray
    M: FloatArray
    _M_inv: FloatArray = field(repr=False)

    @classmethod
    def from_calibration(cls, cal: ArmCalibration, radii_m: float | Sequence[float]) -> MotorMap:
        """The map of ``cal`` for geometric tendon radii ``radii_m`` (per section, or one for all)."""
        G = gain_matrix(cal, radii_m)
        M = total_map(cal, G)
        return cls(G=G, D0_m=offsets_m(cal), M=M, _M_inv=np.asarray(np.linalg.inv(M), dtype=np.float64))

    def shape_from_motors(self, D_mm: object) -> ArmConfiguration:
        """w from motor readings (mm, logs' order and sign), D of shape (6,) or (N, 6)."""
        D = check_motors(D_mm) * MM
        q = -(D - self.D0_m) @ self.M.T
        return ArmConfiguration(q.reshape(*q.shape[:-1], N_SECTIONS, 2))

    def motors_from_shape(self, shape: ArmConfiguration) -> FloatArray:
        """Motor readings (mm) that produce ``shape`` (the inverse of the 6×6 map)."""
        q = shape.q
        if not np.all(np.isfinite(q)):
            raise KinematicsInputError("shape", "contains NaN or inf")
        out: FloatArray = (-q @ self._M_inv.T + self.D0_m) / MM
        return out


def _motor_params(cal: ArmCalibration) -> tuple[FloatArray, FloatArray]:
    play = np.array([m.deadband_mm * MM for sec in cal.sections for m in sec.motors])
    tau = np.array([m.lag_s for sec in cal.sections for m in sec.motors])
    return play, tau


@dataclass(slots=True)
class _DynState:
    play_m: FloatArray
    tau_s: FloatArray
    out: FloatArray | None = None  # after the play (m)
    lagged: FloatArray | None = None  # after the lag (m)

    def step(self, D_m: FloatArray, dt: float) -> FloatArray:
        if self.out is None or self.lagged is None:
            self.out = D_m.copy()
            self.lagged = D_m.copy()
            return self.lagged.copy()
        half = 0.5 * self.play_m
        self.out = np.clip(self.out, D_m - half, D_m + half)
        with np.errstate(divide="ignore"):
            keep = np.where(self.tau_s > 0.0, np.exp(-dt / np.where(self.tau_s > 0.0, self.tau_s, 1.0)), 0.0)
        self.lagged = keep * self.lagged + (1.0 - keep) * self.out
        return self.lagged.copy()


class MotorMapFilter:
    """Streaming D → w with the calibrated backlash (play) and lag per motor and the bend hysteresis per section.

    The 500 Hz path (:meth:`update_m`) works on six Python floats: at this size numpy's per-call overhead is
    most of the cost. :func:`shape_from_log` is the numpy batch twin it is tested against.
    """

    def __init__(self, cal: ArmCalibration, radii_m: float | Sequence[float]) -> None:
        self.map = MotorMap.from_calibration(cal, radii_m)
        play, tau = _motor_params(cal)
        self._half: list[float] = (0.5 * play).tolist()
        self._tau: list[float] = tau.tolist()
        self._rows: list[list[float]] = (-self.map.M).tolist()  # w = (−M)·(D − D0)
        self._d0: list[float] = self.map.D0_m.tolist()
        self._radius: list[float] = hysteresis_rad(cal).tolist()
        self._has_play = any(r > 0.0 for r in self._radius)
        self._keep_dt = math.nan
        self._keep: list[float] = [0.0] * N_MOTORS
        self._out: list[float] | None = None  # after the backlash (m)
        self._lagged: list[float] = []  # after the lag (m)
        self._held: list[float] = []  # the bends the sections hold (rad), flat (w1x, w1y, ..., w3y)

    def reset(self) -> None:
        self._out = None

    def update(self, D_mm: object, dt: float) -> ArmConfiguration:
        """One reading (6,) taken ``dt`` s after the previous one (ignored on the first call)."""
        D = check_motors(D_mm)
        if D.ndim != 1:
            raise KinematicsInputError("D_mm", f"update takes one reading of shape (6,), got {D.shape}")
        w = self.update_m((D * MM).tolist(), dt)
        return ArmConfiguration(np.array(w, dtype=np.float64).reshape(N_SECTIONS, 2))

    def update_m(self, D_m: Sequence[float], dt: float) -> list[float]:
        """:meth:`update` on six finite readings in metres; returns w flat (w1x, w1y, ..., w3y) in rad."""
        if len(D_m) != N_MOTORS or not all(map(math.isfinite, D_m)):
            raise KinematicsInputError("D_m", f"must be {N_MOTORS} finite readings, got {list(D_m)}")
        if not (math.isfinite(dt) and dt >= 0.0):
            raise KinematicsInputError("dt", f"must be finite and >= 0, got {dt}")
        if self._out is None:
            self._out = list(D_m)
            self._lagged = list(D_m)
            self._held = self._map(self._lagged)
            return list(self._held)
        self._lag_step(D_m, dt)
        w = self._map(self._lagged)
        if not self._has_play:
            self._held = w
            return list(w)
        held, rad = self._held, self._radius
        for i in range(N_SECTIONS):  # bend_play's step, operation for operation
            dx, dy = w[2 * i] - held[2 * i], w[2 * i + 1] - held[2 * i + 1]
            n = (dx * dx + dy * dy) ** 0.5
            if n > rad[i]:
                f = 1.0 - rad[i] / n
                held[2 * i] += f * dx
                held[2 * i + 1] += f * dy
        return list(held)

    def _lag_step(self, D_m: Sequence[float], dt: float) -> None:
        """_DynState.step on floats: clip to the play around D, then the first-order lag."""
        if dt != self._keep_dt:
            self._keep_dt = dt
            self._keep = [math.exp(-dt / tau) if tau > 0.0 else 0.0 for tau in self._tau]
        out, lagged = self._out, self._lagged
        assert out is not None
        for j in range(N_MOTORS):
            d, h = D_m[j], self._half[j]
            o = min(max(out[j], d - h), d + h)
            out[j] = o
            k = self._keep[j]
            lagged[j] = k * lagged[j] + (1.0 - k) * o

    def _map(self, D_m: list[float]) -> list[float]:
        x = [d - d0 for d, d0 in zip(D_m, self._d0, strict=True)]
        return [sum(map(operator.mul, row, x)) for row in self._rows]


def compensate_motors(cal: ArmCalibration, D_mm: object, t_s: object) -> FloatArray:
    """Batch twin of :class:`MotorMapFilter`: effective readings (mm), shape (N, 6), for a log with time ``t_s``."""
    D = check_motors(D_mm)
    if D.ndim != 2:
        raise KinematicsInputError("D_mm", f"must have shape (N, 6), got {D.shape}")
    t = np.asarray(t_s, dtype=np.float64)
    if t.shape != (D.shape[0],) or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0.0):
        raise KinematicsInputError("t_s", f"must be finite, non-decreasing, shape ({D.shape[0]},), got {t.shape}")
    play, tau = _motor_params(cal)
    if not np.any(play > 0.0) and not np.any(tau > 0.0):
        return D.copy()
    state = _DynState(play, tau)
    out = np.empty_like(D)
    dts = np.diff(t, prepend=t[0])
    for k in range(D.shape[0]):
        out[k] = state.step(D[k] * MM, float(dts[k]))
    result: FloatArray = out / MM
    return result


def hysteresis_rad(cal: ArmCalibration) -> FloatArray:
    return np.radians([sec.hysteresis_deg for sec in cal.sections])


def play_step(held: FloatArray, w: FloatArray, radius: FloatArray) -> FloatArray:
    """One step of the 2-D play per section: ``held`` (3, 2) follows ``w`` only beyond ``radius`` (3,) rad."""
    d = w - held
    n = np.hypot(d[:, 0], d[:, 1])
    pull = np.where(n > radius, 1.0 - radius / np.where(n > 0.0, n, 1.0), 0.0)
    out: FloatArray = held + pull[:, None] * d
    return out


def bend_play(w: FloatArray, radius: FloatArray) -> FloatArray:
    """The play over a run: w (N, 3, 2) → the bends the sections hold, starting at the first sample."""
    if not np.any(radius > 0.0) or w.shape[0] == 0:
        return w
    rows = w.reshape(w.shape[0], -1).tolist()  # plain floats: the recursion is sequential, numpy per step is slow
    rad = [float(r) for r in radius]
    held = list(rows[0])
    out: list[float] = []
    for row in rows:
        for i in range(N_SECTIONS):
            dx, dy = row[2 * i] - held[2 * i], row[2 * i + 1] - held[2 * i + 1]
            n = (dx * dx + dy * dy) ** 0.5
            if n > rad[i]:
                f = 1.0 - rad[i] / n
                held[2 * i] += f * dx
                held[2 * i + 1] += f * dy
        out.extend(held)
    return np.array(out, dtype=np.float64).reshape(w.shape)


def align_to_imu(cal: ArmCalibration, D_mm: FloatArray, t_s: FloatArray) -> FloatArray:
    """The readings the IMU columns correspond to: D at t − ``imu_delay_s`` (linear interpolation, held at ends)."""
    if cal.imu_delay_s == 0.0:
        return D_mm
    t = t_s - cal.imu_delay_s
    return np.stack([np.interp(t, t_s, D_mm[:, j]) for j in range(D_mm.shape[1])], axis=1)


def shape_from_log(
    cal: ArmCalibration, radii_m: float | Sequence[float], D_mm: object, t_s: object, align: bool = True
) -> ArmConfiguration:
    """Shapes (N, 3, 2) of a logged run, backlash and lag compensated and (``align``) timed like the IMU columns."""
    D = compensate_motors(cal, D_mm, t_s)
    if align:
        D = align_to_imu(cal, D, np.asarray(t_s, dtype=np.float64))
    w = MotorMap.from_calibration(cal, radii_m).shape_from_motors(D).w
    return ArmConfiguration(bend_play(w, hysteresis_rad(cal)))
