"""Loader for the authors' experiment logs (data/authors/*.csv, arclab-hku/AET data_availability).

Column names are matched without their unit suffix, case and surrounding blanks (``length_1 (mm)`` → ``length_1``).
Variants between files: the IMU attitude is ``endN_pitch`` (figures 4a–c) or ``endN_IMU_pitch`` (figure 5a).
Required: time, ``length_1..6`` and the three IMUs' pitch/roll; everything else is optional.
Also read: any column order, CRLF, a UTF-8 BOM or UTF-16 (Excel "Unicode text"), ';' or tab separators (';' with
decimal commas), trailing empty columns, extra non-numeric columns, a last row cut short, and empty/NaN cells (such
rows are dropped and counted), units in the header (``Time (ms)``, ``length_1 (m)``, ``end1_pitch (rad)``; an unknown
unit is an error). Text in a used column, duplicate used columns, ragged rows or no header are errors with the line.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.calibration_errors import LogFormatError

FloatArray = NDArray[np.float64]

_UNIT = re.compile(r"\s*\((.*)\)\s*$")
TIME_NAMES = ("time", "t", "timestamp")

_DEG = {"": 1.0, "degree": 1.0, "degrees": 1.0, "deg": 1.0, "°": 1.0, "rad": 180.0 / math.pi}
_KGCM_PER_NM = 1.0 / 0.0980665
_KGCM = {"": 1.0, "kg·cm": 1.0, "kg*cm": 1.0, "kgcm": 1.0, "kg.cm": 1.0}
_KGCM |= {nm: _KGCM_PER_NM for nm in ("n·m", "nm", "n*m", "n.m")}
_UNITS: list[tuple[re.Pattern[str], dict[str, float]]] = [
    (re.compile(r"time|t|timestamp"), {"": 1.0, "s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}),
    (re.compile(r"length_\d"), {"": 1.0, "mm": 1.0, "cm": 10.0, "m": 1000.0}),
    (re.compile(r"vmotor_\d"), {"": 1.0, "mm/s": 1.0, "cm/s": 10.0, "m/s": 1000.0}),
    (re.compile(r"torque_\d"), _KGCM),
    (re.compile(r"end\d_w[xy]"), {"": 1.0, "rad/s": 1.0, "deg/s": math.pi / 180.0, "°/s": math.pi / 180.0}),
    (re.compile(r"end\d_(imu_|est_)?(pitch|roll)|sec\d_(alpha|beta)"), _DEG),
]
"""Units a header may state, per quantity, as the factor to the unit ArmLog keeps ("" = none stated)."""


def _key(name: str) -> str:
    return _UNIT.sub("", name.replace("\ufeff", "")).strip().lower()


def _unit(name: str) -> str:
    match = _UNIT.search(name)
    return "" if match is None else match.group(1).strip().lower().replace("μ", "µ")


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
    dropped_rows: int = 0  # rows of the file left out for empty or non-finite values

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


def _decode(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LogFormatError(str(path), f"cannot read: {exc.strerror or exc}") from None
    # Excel's "Unicode text" export is UTF-16 with a BOM; everything else here is UTF-8 (BOM or not)
    encoding = "utf-16" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else "utf-8-sig"
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        raise LogFormatError(str(path), f"not a text CSV ({encoding}): {exc.reason} at byte {exc.start}") from None


def _first_record(text: str) -> str:
    """The header record: up to the first line break outside quotes (spreadsheets put "name\n(unit)" in cells)."""
    quoted = False
    for i, ch in enumerate(text):
        if ch == '"':
            quoted = not quoted
        elif ch in "\r\n" and not quoted:
            return text[:i]
    return text


def _delimiter(header: str) -> str:
    """The header's separator: ',' (the authors'), or ';' / tab as spreadsheet exports in other locales write."""
    counts = {d: header.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=lambda d: counts[d])
    return best if counts[best] else ","


def _is_number(cell: str) -> bool:
    try:
        float(cell.replace(",", "."))
    except ValueError:
        return False
    return True


def _read_table(path: Path) -> tuple[list[str], list[tuple[int, list[str]]], bool]:
    """Header, (line number, cells) of every non-blank row, and whether decimals are written with a comma."""
    text = _decode(path)
    if not text.strip():
        raise LogFormatError(str(path), "empty file")
    delimiter = _delimiter(_first_record(text.lstrip("\r\n")))
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter)
    try:
        rows = [(reader.line_num, row) for row in reader if any(c.strip() for c in row)]
    except csv.Error as exc:
        raise LogFormatError(str(path), f"line {reader.line_num}: {exc}") from None
    if not rows:
        raise LogFormatError(str(path), "empty file")
    (_, header), body = rows[0], rows[1:]
    while header and not header[-1].strip():  # trailing empty columns (a spreadsheet's ",,,")
        header = header[:-1]
    if header and all(_is_number(c.strip()) for c in header if c.strip()):
        raise LogFormatError(
            str(path),
            f"line {rows[0][0]}: no header row (the first line is numbers); the authors' data_availability CSVs "
            "have none: take the column names from their .xlsx (as the files in shared/data/authors do)",
        )
    if not body:
        raise LogFormatError(str(path), "no data rows")
    width = len(header)
    out: list[tuple[int, list[str]]] = []
    for k, (line, row) in enumerate(body):
        extra = row[width:]
        if any(c.strip() for c in extra):
            raise LogFormatError(str(path), f"line {line}: {len(row)} fields, header has {width}")
        if len(row) < width and k != len(body) - 1:  # only the last row may be cut short (logging stopped)
            raise LogFormatError(str(path), f"line {line}: {len(row)} fields, header has {width}")
        out.append((line, row[:width] + [""] * (width - len(row))))
    return header, out, delimiter == ";"


_MISSING = {"", "nan", "-nan", "na", "n/a", "null", "none", "-"}


class _Columns:
    """Columns by normalised name, converted to float on first use (empty/NaN cells → NaN, text → error)."""

    def __init__(self, path: Path, header: list[str], rows: list[tuple[int, list[str]]], decimal_comma: bool) -> None:
        self.path = str(path)
        self.header = header
        self.index: dict[str, list[int]] = {}
        for j, h in enumerate(header):
            self.index.setdefault(_key(h), []).append(j)
        self.rows = rows
        self.decimal_comma = decimal_comma
        self.used: list[FloatArray] = []

    def _convert(self, j: int) -> FloatArray:
        cells = [row[j] for _, row in self.rows]
        if self.decimal_comma:
            cells = [c.replace(",", ".") for c in cells]
        try:  # the common case: every cell a number
            fast: FloatArray = np.asarray(cells, dtype=np.float64)
            return fast
        except ValueError:
            pass
        col = np.empty(len(self.rows))
        for i, (line, row) in enumerate(self.rows):
            cell = row[j].strip()
            if cell.lower() in _MISSING:
                col[i] = np.nan
                continue
            try:
                col[i] = float(cells[i])
            except ValueError:
                reason = f"line {line}: column {self.header[j]!r}: not a number: {cell!r}"
                raise LogFormatError(self.path, reason) from None
        return col

    def find(self, *names: str) -> FloatArray | None:
        for n in names:
            js = self.index.get(n)
            if js is None:
                continue
            if len(js) > 1:
                raise LogFormatError(self.path, f"column {n!r} appears {len(js)} times (columns {[j + 1 for j in js]})")
            return self._convert(js[0]) * self._scale(n, js[0])
        return None

    def _scale(self, key: str, j: int) -> float:
        """The factor from the unit the header states to the one ArmLog keeps; an unknown unit is an error."""
        unit = _unit(self.header[j])
        for pattern, table in _UNITS:
            if pattern.fullmatch(key):
                if unit not in table:
                    known = ", ".join(u for u in table if u)
                    raise LogFormatError(self.path, f"column {self.header[j]!r}: unit {unit!r} not one of {known}")
                return table[unit]
        return 1.0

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


def _optional(block: FloatArray | None) -> FloatArray | None:
    """An optional block that is empty throughout (exported but never logged) counts as absent."""
    return None if block is None or not np.any(np.isfinite(block)) else block


def load_log(path: str | Path) -> ArmLog:
    """Read one CSV log; :class:`LogFormatError` names the file and every missing required column.

    Rows with an empty or non-finite value in a column that is used are dropped (``dropped_rows``)."""
    p = Path(path)
    cols = _Columns(p, *_read_table(p))
    t = cols.find(*TIME_NAMES)
    D, miss_d = cols.block([(f"length_{k}",) for k in range(1, 7)])
    imu, miss_i = _per_disk(cols, (("end{i}_imu_pitch", "end{i}_pitch"), ("end{i}_imu_roll", "end{i}_roll")))
    missing = (["Time (s)"] if t is None else []) + miss_d + miss_i
    if t is None or D is None or imu is None:
        raise LogFormatError(str(p), f"missing columns: {', '.join(missing)}", tuple(missing))
    torque = _optional(cols.block([(f"torque_{k}",) for k in range(1, 7)])[0])
    speed = _optional(cols.block([(f"vmotor_{k}",) for k in range(1, 7)])[0])
    rates = _optional(_per_disk(cols, (("end{i}_wx",), ("end{i}_wy",)))[0])
    ab = _optional(_per_disk(cols, (("sec{i}_alpha",), ("sec{i}_beta",)))[0])
    est = _optional(_per_disk(cols, (("end{i}_est_pitch",), ("end{i}_est_roll",)))[0])
    blocks = [t, D, imu, torque, rates, speed, ab, est]
    n = t.shape[0]
    ok = np.all([np.isfinite(b.reshape(n, -1)).all(axis=1) for b in blocks if b is not None], axis=0)
    if not np.any(ok):
        raise LogFormatError(str(p), f"no usable rows: all {n} have empty or non-finite values")
    if np.any(np.diff(t[ok]) < 0.0):
        line = cols.rows[int(np.flatnonzero(ok)[np.flatnonzero(np.diff(t[ok]) < 0.0)[0] + 1])][0]
        raise LogFormatError(str(p), f"line {line}: time column is not non-decreasing")

    def keep(b: FloatArray | None) -> FloatArray | None:
        return None if b is None else b[ok]

    dropped = int(n - np.count_nonzero(ok))
    return ArmLog(str(p), t[ok], D[ok], imu[ok], keep(torque), keep(rates), keep(speed), keep(ab), keep(est), dropped)
