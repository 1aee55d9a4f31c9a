"""Fit the arm calibration block to logs: minimise the tilt error of the modelled end disks against their IMUs.

The error of one disk at one sample is the angle between the modelled and measured gravity directions in the IMU
frame (branch- and yaw-free, docs/arm-model.md#frames). The fit is ``scipy.optimize.least_squares`` on the chord
u_model − u_imu (≈ the angle for small errors) with a soft-L1 loss, each file weighted equally, and a weak prior
pulling every parameter to its nominal value (so an unexcited parameter stays put instead of wandering).
Parameter groups are named (:data:`GROUPS`) and combined into models (:data:`MODELS`) compared by held-out error.

Findings on data/authors (leave-one-file-out over files 1, 2, 3, 7; mean tilt error per disk, degrees):
files 2 and 3 read the third IMU turned 180° about its axis (:mod:`~aet_rt.kinematics.calibration_audit`; it
looks like a reversed motor-5 column, and is not). Once that is corrected, two effects carry from file to file:
a section's tendon pull also bends the section it passes through (distal drag driven by the own-tendon term,
tendon-length conserving: κ2 ≈ 0.13 of section 3's into section 2, κ1 ≈ 0.03 of section 2's into section 1),
and friction holds each bend within ~0.6–1.4° of where it was last pushed (per-section 2-D play), plus a ~10 ms
IMU delay: 6 parameters, the authors' map otherwise fixed. Held out, the multi-section file 1 goes from
4.36/5.81/5.41 (authors' solver) to 3.98/4.21/4.95, file 7 from 2.51/3.24/3.86 to 2.36/2.85/3.76, file 2 from
4.33/8.16/6.05 to 4.10/5.76/6.04; file 3 from 5.38/7.16/4.70 to 5.02/4.60/4.76 (its third disk loses 0.06°).
Driving the drag by the whole mapped bend (``drag_from: map``) or leaving κ1 free (``dragfree+…``) wins more
on some disks and loses file 7's first or files 2/3's third disk by 0.1–0.3°. Free couplings, per-motor radii,
section gains, tendon angles, IMU mounts, motor backlash and lag fit their own files and lose on a held-out one
(file 1's third disk rises to 5.5–7°).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from aet_rt.config.calibration import ArmCalibration
from aet_rt.kinematics.attitude import gravity_directions, gravity_from_pitch_roll
from aet_rt.kinematics.calibration_errors import FitError
from aet_rt.kinematics.logs import ArmLog
from aet_rt.kinematics.motor_map import shape_from_log

FloatArray = NDArray[np.float64]
Path_ = tuple[str | int, ...]


@dataclass(frozen=True, slots=True)
class FittedParam:
    """One fitted scalar: its path in the calibration tree, nominal value, prior scale and bounds."""

    path: Path_
    nominal: float
    prior: float
    lo: float
    hi: float
    tied: tuple[Path_, ...] = ()  # further paths that take the same value (e.g. both motors of a section)

    @property
    def name(self) -> str:
        out = ""
        for p in self.path:
            out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
        return out


def _motor(i: int, k: int, key: str) -> Path_:
    return ("sections", i, "motors", k, key)


def _gains(radius_mm: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(_motor(i, k, "effective_radius_mm"), radius_mm[i], 8.0, 8.0, 55.0)
            for i in range(3) for k in (0, 1)]


def _section_gains(radius_mm: Sequence[float]) -> list[FittedParam]:
    return [
        FittedParam(_motor(i, 0, "effective_radius_mm"), radius_mm[i], 8.0, 8.0, 55.0,
                    (_motor(i, 1, "effective_radius_mm"),))
        for i in range(3)
    ]


def _coupling(_: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(_motor(i, k, "coupling"), 1.0, 0.5, 0.0, 1.5) for i in (1, 2) for k in (0, 1)]


def _axes(_: Sequence[float]) -> list[FittedParam]:
    out = [FittedParam(("base_yaw_deg",), 0.0, 20.0, -60.0, 60.0)]
    return out + [FittedParam(("sections", i, "motor_axes_deg"), 0.0, 20.0, -60.0, 60.0) for i in (1, 2)]


def _mounts(_: Sequence[float]) -> list[FittedParam]:
    return [
        FittedParam(("sections", i, "imu_mount", key), 0.0, 5.0, -20.0, 20.0)
        for i in range(3)
        for key in ("tilt_x_deg", "tilt_y_deg")
    ]


def _mount_yaw(_: Sequence[float]) -> list[FittedParam]:
    # Disk 1's IMU yaw is the gauge of the base yaw; only disks 2 and 3 get one.
    return [FittedParam(("sections", i, "imu_mount", "yaw_deg"), 0.0, 10.0, -45.0, 45.0) for i in (1, 2)]


def _offsets(_: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(_motor(i, k, "offset_mm"), 0.0, 1.0, -10.0, 10.0) for i in range(3) for k in (0, 1)]


def _delay(_: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(("imu_delay_s",), 0.0, 0.2, -0.4, 0.4)]


def _lag(_: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(_motor(i, k, "lag_s"), 0.0, 0.3, 0.0, 1.5) for i in range(3) for k in (0, 1)]


def _backlash(_: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(_motor(i, k, "deadband_mm"), 0.0, 2.0, 0.0, 8.0) for i in range(3) for k in (0, 1)]


def _hysteresis(_: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(("sections", i, "hysteresis_deg"), 0.0, 2.0, 0.0, 8.0) for i in range(3)]


def _hysteresis_one(_: Sequence[float]) -> list[FittedParam]:
    paths = [("sections", i, "hysteresis_deg") for i in range(3)]
    return [FittedParam(paths[0], 0.0, 2.0, 0.0, 8.0, tuple(paths[1:]))]


def _drag(_: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(("sections", i, "drag"), 0.0, 0.1, -0.4, 0.4) for i in (0, 1)]


def _drag_tight(_: Sequence[float]) -> list[FittedParam]:
    # κ1 (section 2 on section 1) is pulled harder to 0: files 2/3 (extreme bends) ask for 0.05–0.07, file 7 for less
    return [FittedParam(("sections", 0, "drag"), 0.0, 0.02, -0.4, 0.4),
            FittedParam(("sections", 1, "drag"), 0.0, 0.1, -0.4, 0.4)]


def _drag_distal(_: Sequence[float]) -> list[FittedParam]:
    return [FittedParam(("sections", 1, "drag"), 0.0, 0.1, -0.4, 0.4)]


GROUPS: dict[str, Callable[[Sequence[float]], list[FittedParam]]] = {
    "gains": _gains,
    "section_gains": _section_gains,
    "coupling": _coupling,
    "axes": _axes,
    "mounts": _mounts,
    "mount_yaw": _mount_yaw,
    "offsets": _offsets,
    "delay": _delay,
    "lag": _lag,
    "backlash": _backlash,
    "hysteresis": _hysteresis,
    "hysteresis1": _hysteresis_one,
    "drag": _drag,
    "drag2": _drag_distal,
    "drag_tight": _drag_tight,
}

MODELS: dict[str, tuple[str, ...]] = {
    "delay": ("delay",),
    "hyst": ("hysteresis",),
    "drag+delay": ("drag_tight", "delay"),
    "drag2+hyst+delay": ("drag2", "hysteresis", "delay"),
    "drag+hyst+delay": ("drag_tight", "hysteresis", "delay"),  # the shipped model
    "coupling+drag2+hyst+delay": ("coupling", "drag2", "hysteresis", "delay"),
    "sgains+drag2+hyst+delay": ("section_gains", "drag2", "hysteresis", "delay"),
    "sgains+drag+hyst+delay": ("section_gains", "drag_tight", "hysteresis", "delay"),
    "dragfree+hyst+delay": ("drag", "hysteresis", "delay"),
    "hyst1": ("hysteresis1",),
    "hyst+delay": ("hysteresis", "delay"),
    "sgains+hyst+delay": ("section_gains", "hysteresis", "delay"),
    "sgains+hyst1+delay": ("section_gains", "hysteresis1", "delay"),
    "sgains+coupling+hyst+delay": ("section_gains", "coupling", "hysteresis", "delay"),
    "coupling+hyst+delay": ("coupling", "hysteresis", "delay"),
    "backlash": ("backlash",),
    "lag": ("lag",),
    "backlash+delay": ("backlash", "delay"),
    "axes+delay": ("axes", "delay"),
    "coupling+delay": ("coupling", "delay"),
    "lag+delay": ("lag", "delay"),
    "sgains+delay": ("section_gains", "delay"),
    "sgains+coupling+delay": ("section_gains", "coupling", "delay"),
    "map+delay": ("gains", "coupling", "delay"),
    "map+backlash+delay": ("gains", "coupling", "backlash", "delay"),
    "gains": ("gains",),
    "map": ("gains", "coupling"),
    "map+axes": ("gains", "coupling", "axes"),
    "map+mounts": ("gains", "coupling", "mounts"),
    "map+axes+mounts": ("gains", "coupling", "axes", "mounts", "mount_yaw"),
    "map+mounts+delay": ("gains", "coupling", "mounts", "delay"),
    "map+mounts+backlash": ("gains", "coupling", "mounts", "backlash"),
    "map+mounts+lag": ("gains", "coupling", "mounts", "lag", "delay"),
    "full": ("gains", "coupling", "axes", "mounts", "mount_yaw", "delay", "lag", "backlash"),
}


def model_params(model: str, radius_mm: Sequence[float]) -> list[FittedParam]:
    if model not in MODELS:
        raise FitError(f"unknown model {model!r}; choose one of {', '.join(MODELS)}")
    return [p for g in MODELS[model] for p in GROUPS[g](radius_mm)]


def _get(tree: Any, path: Path_) -> Any:
    for p in path:
        tree = tree[p]
    return tree


def _set(tree: Any, path: Path_, value: float) -> None:
    _get(tree, path[:-1])[path[-1]] = value


def _tree(cal: ArmCalibration) -> dict[str, Any]:
    t = cal.model_dump(exclude={"fit"})
    t["sections"] = [dict(s, motors=[dict(m) for m in s["motors"]]) for s in t["sections"]]
    return t


def apply_params(base: ArmCalibration, params: Sequence[FittedParam], x: FloatArray) -> ArmCalibration:
    """``base`` with the fitted values ``x`` written at the parameters' paths."""
    tree = _tree(base)
    for p, v in zip(params, x, strict=True):
        for path in (p.path, *p.tied):
            _set(tree, path, float(v))
    return ArmCalibration.model_validate(tree)


def read_params(cal: ArmCalibration, params: Sequence[FittedParam]) -> FloatArray:
    tree = _tree(cal)
    vals = [_get(tree, p.path) for p in params]
    return np.array([p.nominal if v is None else float(v) for p, v in zip(params, vals, strict=True)])


@dataclass(frozen=True, slots=True)
class FitData:
    """A log prepared for fitting: motor readings with any column-sign correction applied, IMU gravity directions."""

    name: str
    t_s: FloatArray
    D_mm: FloatArray
    u_imu: FloatArray  # (N, 3, 3)
    flips: tuple[int, ...] = ()  # 0-based motor columns whose sign this log has reversed
    disks: tuple[int, ...] = (0, 1, 2)  # end disks (0-based) that enter the fit
    # Rows that count (a held-in or held-out segment); the motor dynamics still run over the whole log.
    use: NDArray[np.bool_] | None = None
    turned: tuple[int, ...] = ()  # 0-based end disks whose IMU this log has turned 180° about its axis

    @classmethod
    def from_log(
        cls, log: ArmLog, flips: Sequence[int] = (), disks: Sequence[int] = (0, 1, 2), turned: Sequence[int] = ()
    ) -> FitData:
        D = log.D_mm.copy()
        for j in flips:
            D[:, j] = -D[:, j]
        u = gravity_from_pitch_roll(log.imu_pitch_roll_deg)
        for i in turned:
            u[:, i, :2] = -u[:, i, :2]  # R_z(π) of the IMU frame: gravity's x, y components change sign
        return cls(log.path, log.t_s, D, u, tuple(flips), tuple(disks), None, tuple(turned))

    def rows(self, mask: NDArray[np.bool_]) -> FitData:
        use = mask if self.use is None else (mask & self.use)
        return FitData(self.name, self.t_s, self.D_mm, self.u_imu, self.flips, self.disks, use, self.turned)

    def used(self, a: FloatArray) -> FloatArray:
        out: FloatArray = a if self.use is None else a[self.use]
        return out


def model_gravity(cal: ArmCalibration, radius_mm: Sequence[float], data: FitData) -> FloatArray:
    """Modelled u (N, 3, 3) at the IMU sample times (the IMU lags the encoders by ``imu_delay_s``)."""
    shape = shape_from_log(cal, [r * 1e-3 for r in radius_mm], data.D_mm, data.t_s)
    return gravity_directions(shape, cal)


def tilt_errors_deg(cal: ArmCalibration, radius_mm: Sequence[float], data: FitData) -> FloatArray:
    """Per-sample, per-disk angle (degrees) between modelled and IMU gravity directions, shape (N, 3)."""
    u, v = data.used(model_gravity(cal, radius_mm, data)), data.used(data.u_imu)
    cross = np.linalg.norm(np.cross(u, v), axis=-1)
    out: FloatArray = np.degrees(np.arctan2(cross, np.sum(u * v, axis=-1)))
    return out


@dataclass(frozen=True, slots=True)
class Summary:
    mean: FloatArray
    median: FloatArray
    p95: FloatArray
    n: int

    @classmethod
    def of(cls, err_deg: FloatArray) -> Summary:
        return cls(err_deg.mean(0), np.median(err_deg, 0), np.percentile(err_deg, 95, axis=0), err_deg.shape[0])

    def line(self) -> str:
        def f(a: FloatArray) -> str:
            return "/".join(f"{v:.2f}" for v in a)

        return f"mean {f(self.mean)}  median {f(self.median)}  p95 {f(self.p95)}  (n={self.n})"


@dataclass(frozen=True)
class FitResult:
    calibration: ArmCalibration
    params: list[FittedParam]
    x: FloatArray
    std: FloatArray
    cost: float
    model: str
    fitted_from: tuple[str, ...] = field(default=())
    prior_weight: float = 1.0

    @property
    def n_parameters(self) -> int:
        return len(self.params)


def fit_calibration(
    data: Sequence[FitData],
    base: ArmCalibration,
    radius_mm: Sequence[float],
    model: str = "map+mounts",
    step: int = 4,
    prior_weight: float = 1.0,
    loss_scale_deg: float = 3.0,
) -> FitResult:
    """Fit the parameters of ``model`` on ``data`` (every ``step``-th sample enters the cost)."""
    if not data:
        raise FitError("no data to fit")
    params = model_params(model, radius_mm)
    # The prior pulls towards the starting calibration (the ideal map, or e.g. the authors' gains).
    nominal = np.clip(read_params(base, params), [p.lo for p in params], [p.hi for p in params])
    lo = np.array([p.lo for p in params])
    # start off a bound: a play or lag of exactly 0 has no usable finite-difference slope
    prior = np.array([p.prior for p in params])
    x0 = np.maximum(nominal, lo + 0.05 * prior)
    counts = [max(1, d.used(d.t_s).shape[0] // step) for d in data]
    weights = [1.0 / np.sqrt(c) for c in counts]
    n_total = sum(counts)
    prior_w = prior_weight / np.sqrt(max(1, n_total))

    s = np.radians(loss_scale_deg)

    def robust(e: FloatArray) -> FloatArray:
        # soft-L1 on each disk's chord, applied as a rescaling so the prior below stays quadratic
        a2 = np.sum(e * e, axis=-1, keepdims=True)
        rho = 2.0 * s * s * (np.sqrt(1.0 + a2 / (s * s)) - 1.0)
        out: FloatArray = e * np.sqrt(rho / np.maximum(a2, 1e-30))
        return out

    def residuals(x: FloatArray) -> FloatArray:
        cal = apply_params(base, params, x)
        parts = [
            w * robust(d.used(model_gravity(cal, radius_mm, d) - d.u_imu)[::step, list(d.disks)]).ravel()
            for d, w in zip(data, weights, strict=True)
        ]
        parts.append(prior_w * (x - nominal) / prior)
        return np.concatenate(parts)

    res = least_squares(
        residuals,
        x0,
        bounds=([p.lo for p in params], [p.hi for p in params]),
        x_scale=prior,
        diff_step=1e-4,
        max_nfev=60 * (len(params) + 1),
    )
    if not res.success and res.status <= 0:
        raise FitError(f"least_squares failed: {res.message}")
    cal = apply_params(base, params, res.x)
    std = _std(res.jac, res.fun, len(params))
    names = tuple(d.name for d in data)
    return FitResult(cal, params, res.x, std, float(res.cost), model, names, prior_weight)


def _std(J: FloatArray, r: FloatArray, n: int) -> FloatArray:
    dof = max(1, r.size - n)
    s2 = float(r @ r) / dof
    try:
        cov = np.linalg.pinv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        return np.full(n, np.nan)
    out: FloatArray = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return out
