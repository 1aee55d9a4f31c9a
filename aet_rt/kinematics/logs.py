"""Loader for the authors' experiment logs (data/authors/*.csv, arclab-hku/AET data_availability).

Column names are matched without their unit suffix, case and surrounding blanks (``length_1 (mm)`` → ``length_1``).
Variants between files: the IMU attitude is ``endN_pitch`` (figures 4a–c) or ``endN_IMU_pitch`` (figure 5a).
Required: time, ``length_1..6`` and the three IMUs' pitch/roll; everything else is optional.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.calibration_errors import LogFormatError

FloatArray = NDArray[np.float64]

_UNIT = re.compile(r"\s*\(.*\)\s*$")
TIME_NAMES = ("time", "t", "timestamp")


def _key(name: str) -> str:
    return _UNIT.sub("", name.replace("\ufeff", "")).strip().lower()


@dataclass(frozen=True, slots=True)
class ArmLog:
    """One log: N samples. Angles in degrees and lengths in mm, as in the files (convert at use)."""

    path: str
    t_s: FloatArray  # (N,)
    D_mm: FloatArray  # (N, 6) motor encoder displacement, logs' order and sign
    imu_pitch_roll_deg: FloatArray  # (N, 3, 2) end-disk IMU (WitMotion ZYX pitch, roll)
    torque_kgcm: FloatArray | None = None  # (N, 6) reel torque (servo load)
    rates_rad_s: FloatArray | None = None  # (N, 3, 2) end-disk rates (wx, wy)
    motor_speed_mm_s: FloatArray | None = None  # (N, 6)
    authors_alpha_beta_deg: FloatArray | None = None  # (N, 3, 2) the authors' (α, β) estimate
    authors_est_raw_deg: FloatArray | None = None  # (N, 3, 2) the ``endN_est_pitch/roll`` columns as stored

    @property
    def n(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def authors_estimate_deg(self) -> FloatArray | None:
        """The authors' estimated (pitch, roll) in the IMU's branch: pitch = est_roll, roll = est_pitch − 180°."""
        raw = self.authors_est_raw_deg
        if raw is None:
            return None
        roll = (raw[..., 0] - 180.0 + 180.0) % 360.0 - 180.0
        out: FloatArray = np.stack([raw[..., 1], roll], axis=-1)
        return out

    def select(self, mask: NDArray[np.bool_] | slice) -> ArmLog:
        """The rows in ``mask`` (a boolean array or a slice), e.g. a held-out segment."""

        def pick(a: FloatArray | None) -> FloatArray | None:
            return None if a is None else a[mask]

        return ArmLog(
            self.path,
            self.t_s[mask],
            self.D_mm[mask],
            self.imu_pitch_roll_deg[mask],
            pick(self.torque_kgcm),
            pick(self.rates_rad_s),
            pick(self.motor_speed_mm_s),
            pick(self.authors_alpha_beta_deg),
            pick(self.authors_est_raw_deg),
        )


def _read_table(path: Path) -> tuple[list[str], FloatArray]:
    try:
        with path.open(encoding="utf-8-sig", newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(str(path), f"cannot read: {exc}") from None
    if not rows:
        raise LogFormatError(str(path), "empty file")
    header, body = rows[0], [r for r in rows[1:] if any(c.strip() for c in r)]
    if not body:
        raise LogFormatError(str(path), "no data rows")
    data = np.empty((len(body), len(header)))
    for i, row in enumerate(body):
        if len(row) != len(header):
            raise LogFormatError(str(path), f"line {i + 2}: {len(row)} fields, header has {len(header)}")
        try:
            data[i] = [float(c) for c in row]
        except ValueError as exc:
            raise LogFormatError(str(path), f"line {i + 2}: {exc}") from None
    return header, data


class _Columns:
    def __init__(self, path: Path, header: list[str], data: FloatArray) -> None:
        self.path = str(path)
        self.index = {_key(h): j for j, h in enumerate(header)}
        self.data = data

    def find(self, *names: str) -> FloatArray | None:
        for n in names:
            j = self.index.get(n)
            if j is not None:
                col: FloatArray = self.data[:, j]
                return col
        return None

    def block(self, patterns: list[tuple[str, ...]]) -> tuple[FloatArray | None, list[str]]:
        cols, missing = [], []
        for names in patterns:
            c = self.find(*names)
            if c is None:
                missing.append(names[0])
            else:
                cols.append(c)
        return (np.stack(cols, axis=-1) if not missing else None), missing


def _per_disk(cols: _Columns, stems: tuple[tuple[str, ...], tuple[str, ...]]) -> tuple[FloatArray | None, list[str]]:
    patterns = [tuple(s.format(i=i) for s in stem) for i in (1, 2, 3) for stem in stems]
    flat, missing = cols.block(patterns)
    return (None if flat is None else flat.reshape(-1, 3, 2)), missing


def load_log(path: str | Path) -> ArmLog:
    """Read one CSV log; :class:`LogFormatError` names the file and every missing required column."""
    p = Path(path)
    header, data = _read_table(p)
    cols = _Columns(p, header, data)
    t = cols.find(*TIME_NAMES)
    D, miss_d = cols.block([(f"length_{k}",) for k in range(1, 7)])
    imu, miss_i = _per_disk(cols, (("end{i}_imu_pitch", "end{i}_pitch"), ("end{i}_imu_roll", "end{i}_roll")))
    missing = (["Time (s)"] if t is None else []) + miss_d + miss_i
    if t is None or D is None or imu is None:
        raise LogFormatError(str(p), f"missing columns: {', '.join(missing)}", tuple(missing))
    if not np.all(np.isfinite(data)):
        raise LogFormatError(str(p), "non-finite values in the data")
    if np.any(np.diff(t) < 0.0):
        raise LogFormatError(str(p), "time column is not non-decreasing")
    torque, _ = cols.block([(f"torque_{k}",) for k in range(1, 7)])
    speed, _ = cols.block([(f"vmotor_{k}",) for k in range(1, 7)])
    rates, _ = _per_disk(cols, (("end{i}_wx",), ("end{i}_wy",)))
    ab, _ = _per_disk(cols, (("sec{i}_alpha",), ("sec{i}_beta",)))
    est, _ = _per_disk(cols, (("end{i}_est_pitch",), ("end{i}_est_roll",)))
    return ArmLog(str(p), t, D, imu, torque, rates, speed, ab, est)
