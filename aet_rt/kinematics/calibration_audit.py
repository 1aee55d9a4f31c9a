"""Per-log convention checks run before a fit: an end-disk IMU turned 180° about its axis, a reversed motor column.

Both are properties of how one session was wired or logged, not of the arm, so they are found on each log by
itself (against the base calibration) and corrected in that log only, for every estimator scored on it. On
data/authors, files 2 and 3 read the third IMU turned by 180° (its x and y swap sign): with that correction
the third disk's error of the authors' own solver drops from 30°+ to ~5°, and the second disk's residual follows
the distal drag seen in files 1 and 7. (Read instead as a reversed motor-5 column, as earlier, disk 3 stays at
13–15° and disk 2 contradicts the other files.)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from aet_rt.config.calibration import ArmCalibration
from aet_rt.kinematics.calibration import FitData, FloatArray, Summary, tilt_errors_deg
from aet_rt.kinematics.logs import ArmLog


def _mean(cal: ArmCalibration, radius_mm: Sequence[float], data: FitData) -> FloatArray:
    return Summary.of(tilt_errors_deg(cal, radius_mm, data)).mean


def audit_imu_turns(
    cal: ArmCalibration, radius_mm: Sequence[float], log: ArmLog, factor: float = 1.5, margin_deg: float = 5.0
) -> tuple[int, ...]:
    """End disks whose IMU reads as turned 180° about its axis in this log (mean error lower by both margins)."""
    base_err = _mean(cal, radius_mm, FitData.from_log(log))
    turned = []
    for i in range(3):
        err = _mean(cal, radius_mm, FitData.from_log(log, turned=(i,)))[i]
        if err * factor < base_err[i] and err + margin_deg < base_err[i]:
            turned.append(i)
    return tuple(turned)


def audit_signs(
    cal: ArmCalibration,
    radius_mm: Sequence[float],
    log: ArmLog,
    factor: float = 1.25,
    margin_deg: float = 2.0,
    turned: Sequence[int] = (),
) -> tuple[int, ...]:
    """Motor columns whose reversed sign fits this log's IMUs clearly better (a column-convention check).

    Reversing a column is reported when it lowers the mean tilt error of some disk by ``factor`` and by more
    than ``margin_deg`` without making any disk worse than that margin.
    """
    base_err = _mean(cal, radius_mm, FitData.from_log(log, turned=turned))
    flips = []
    for j in range(6):
        err = _mean(cal, radius_mm, FitData.from_log(log, (j,), turned=turned))
        better = (err * factor < base_err) & (err + margin_deg < base_err)
        if np.any(better) and np.all(err <= base_err + margin_deg):
            flips.append(j)
    return tuple(flips)


def audit_log(cal: ArmCalibration, radius_mm: Sequence[float], log: ArmLog) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(turned IMUs, reversed motor columns) of one log; the IMUs are checked first (they explain more)."""
    turned = audit_imu_turns(cal, radius_mm, log)
    return turned, audit_signs(cal, radius_mm, log, turned=turned)
