"""Held-out evaluation of calibration fits: file hold-out, leave-one-file-out, interleaved segments.

Every score reported here is on data the fit did not see. A log whose column sign disagrees with the base
calibration for some motor, or an end-disk IMU turned 180° about its axis
(:func:`~aet_rt.kinematics.calibration_audit.audit_log`), is scored with that corrected (and says so); the end disks
a reversed motor drives are left out of any fit that uses the log.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aet_rt.config.calibration import LOG_CONVENTIONS, ArmCalibration, FitRecord, MotorCalibration
from aet_rt.kinematics.attitude import gravity_from_pitch_roll
from aet_rt.kinematics.calibration import (
    FitData,
    FitResult,
    Summary,
    fit_calibration,
    tilt_errors_deg,
)
from aet_rt.kinematics.calibration_audit import audit_log
from aet_rt.kinematics.logs import ArmLog

FloatArray = NDArray[np.float64]

# The authors' logged solver (docs/arm-model.md#motor-map; reproduced from their (α, β) columns): own gains
# 42.0 / 41.6 / 48.0 mrad/mm, coupling 0.875 / 0.625 to the previous section's reading, in the logs' column conventions.
AUTHORS_GAIN_MRAD_PER_MM = (42.0, 41.6, 48.0)
AUTHORS_COUPLING = (1.0, 0.875, 0.625)


def authors_solver() -> ArmCalibration:
    sections = []
    for sec, gain, c in zip(LOG_CONVENTIONS.sections, AUTHORS_GAIN_MRAD_PER_MM, AUTHORS_COUPLING, strict=True):
        motors: tuple[MotorCalibration, MotorCalibration] = (
            sec.motors[0].model_copy(update={"effective_radius_mm": 1000.0 / gain, "coupling": c}),
            sec.motors[1].model_copy(update={"effective_radius_mm": 1000.0 / gain, "coupling": c}),
        )
        sections.append(sec.model_copy(update={"motors": motors}))
    return LOG_CONVENTIONS.model_copy(update={"sections": tuple(sections)})


@dataclass(frozen=True)
class PreparedLog:
    log: ArmLog
    flips: tuple[int, ...]
    fit: FitData  # disks driven by a flipped motor left out
    score: FitData  # all disks, flipped columns and turned IMUs corrected
    turned: tuple[int, ...] = ()

    @property
    def name(self) -> str:
        return Path(self.log.path).name


def prepare(logs: Sequence[ArmLog], base: ArmCalibration, radius_mm: Sequence[float], audit: bool) -> list[PreparedLog]:
    out = []
    for log in logs:
        turned, flips = audit_log(base, radius_mm, log) if audit else ((), ())
        first_bad = min((j // 2 for j in flips), default=3)
        fit = FitData.from_log(log, (), tuple(range(first_bad)), turned)
        out.append(PreparedLog(log, flips, fit, FitData.from_log(log, flips, turned=turned), turned))
    return out


def authors_errors(log: ArmLog, u_imu: FloatArray | None = None) -> FloatArray | None:
    """Tilt error (N, 3) of the authors' own logged estimate, where the log has it (``u_imu``: corrected IMUs)."""
    est = log.authors_estimate_deg
    if est is None:
        return None
    u = gravity_from_pitch_roll(est)
    v = gravity_from_pitch_roll(log.imu_pitch_roll_deg) if u_imu is None else u_imu
    out: FloatArray = np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1)))
    return out


@dataclass(frozen=True)
class HeldOutScore:
    name: str
    flips: tuple[int, ...]
    ideal: Summary
    authors_solver: Summary
    authors_logged: Summary | None
    after: Summary
    turned: tuple[int, ...] = ()


def score(
    fitted: ArmCalibration, prepared: PreparedLog, radius_mm: Sequence[float], rows: NDArray[np.bool_] | None = None
) -> HeldOutScore:
    data = prepared.score if rows is None else prepared.score.rows(rows)
    log = prepared.log if rows is None else prepared.log.select(rows)
    name = prepared.name if rows is None else f"{prepared.name} (held-out segments)"
    logged = authors_errors(log, data.used(data.u_imu))
    return HeldOutScore(
        name,
        prepared.flips,
        Summary.of(tilt_errors_deg(LOG_CONVENTIONS, radius_mm, data)),
        Summary.of(tilt_errors_deg(authors_solver(), radius_mm, data)),
        None if logged is None else Summary.of(logged),
        Summary.of(tilt_errors_deg(fitted, radius_mm, data)),
        prepared.turned,
    )


def _r3(a: FloatArray) -> tuple[float, float, float]:
    return (round(float(a[0]), 3), round(float(a[1]), 3), round(float(a[2]), 3))


def fold_std(folds: Sequence[FitResult]) -> FloatArray | None:
    """Jackknife standard deviation of the parameters over leave-one-out fits (None for fewer than 2)."""
    if len(folds) < 2:
        return None
    x = np.stack([f.x for f in folds])
    n = x.shape[0]
    out: FloatArray = np.sqrt((n - 1) / n * np.sum((x - x.mean(0)) ** 2, axis=0))
    return out


def with_record(
    result: FitResult,
    scores: Sequence[HeldOutScore],
    held_out: Sequence[str],
    scheme: str = "held-out files",
    folds: Sequence[FitResult] = (),
) -> ArmCalibration:
    """The fitted calibration carrying its provenance, parameter std and held-out scores (per file and pooled)."""
    jack = fold_std(folds)
    rec = FitRecord(
        fitted_from=tuple(Path(n).name for n in result.fitted_from),
        held_out=tuple(held_out),
        model=f"{result.model}; prior weight {result.prior_weight:g}; held-out scores: {scheme}",
        n_parameters=result.n_parameters,
        held_out_mean_deg=_mean3([s.after.mean for s in scores]),
        held_out_p95_deg=_mean3([s.after.p95 for s in scores]),
        ideal_mean_deg=_mean3([s.ideal.mean for s in scores]),
        authors_mean_deg=_mean3([s.authors_solver.mean for s in scores]),
        std={p.name: float(f"{s:.4g}") for p, s in zip(result.params, result.std, strict=True)},
        fold_std={} if jack is None else {p.name: float(f"{s:.4g}") for p, s in zip(result.params, jack, strict=True)},
        per_file_mean_deg={s.name: _r3(s.after.mean) for s in scores},
        per_file_authors_deg={s.name: _r3(s.authors_solver.mean) for s in scores},
    )
    return result.calibration.model_copy(update={"fit": rec})


def _mean3(arrays: Sequence[FloatArray]) -> tuple[float, float, float] | None:
    if not arrays:
        return None
    m = np.mean(np.stack(arrays), axis=0)
    return (round(float(m[0]), 3), round(float(m[1]), 3), round(float(m[2]), 3))


def fit_on(
    train: Sequence[PreparedLog],
    base: ArmCalibration,
    radius_mm: Sequence[float],
    model: str,
    step: int,
    prior_weight: float,
    loss_scale_deg: float = 3.0,
) -> FitResult:
    data = [p.fit for p in train]
    return fit_calibration(data, base, radius_mm, model, step, prior_weight, loss_scale_deg)


def leave_one_file_out(
    prepared: Sequence[PreparedLog],
    base: ArmCalibration,
    radius_mm: Sequence[float],
    model: str,
    step: int,
    prior_weight: float,
    loss_scale_deg: float = 3.0,
) -> list[tuple[HeldOutScore, FitResult]]:
    out = []
    for k, held in enumerate(prepared):
        train = [p for j, p in enumerate(prepared) if j != k]
        res = fit_on(train, base, radius_mm, model, step, prior_weight, loss_scale_deg)
        out.append((score(res.calibration, held, radius_mm), res))
    return out


def block_mask(t_s: FloatArray, block_s: float, odd: bool) -> NDArray[np.bool_]:
    """Interleaved time blocks: the even (or odd) ``block_s``-long blocks of a log."""
    idx = np.floor((t_s - t_s[0]) / block_s).astype(np.int64)
    out: NDArray[np.bool_] = (idx % 2 == 1) if odd else (idx % 2 == 0)
    return out
