"""Logs of the arm that are not the authors' files byte for byte: the same columns as a spreadsheet, another
logger or another locale writes them. Each variant must load to exactly the arrays of the plain file; a file
that is truly unusable must be refused with a LogFormatError naming the file and the line.

The reference table has the authors' header (figure 4a) and seeded values; every variant is derived from it.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from aet_rt.kinematics.calibration_errors import LogFormatError
from aet_rt.kinematics.logs import ArmLog, load_log
from aet_rt.kinematics.workspace import load_authors_map

HEADER = (
    ["Time (s)"]
    + [f"length_{k} (mm)" for k in range(1, 7)]
    + [f"torque_{k} (kg·cm)" for k in range(1, 7)]
    + [f"end{i}_{a} (degree)" for i in (1, 2, 3) for a in ("pitch", "roll")]
    + [f"end{i}_{w} (rad/s)" for i in (1, 2, 3) for w in ("wy", "wx")]
)
N = 40


def _table() -> list[list[str]]:
    rng = np.random.default_rng(11)
    values = np.round(rng.normal(0.0, 20.0, (N, len(HEADER))), 3)
    values[:, 0] = np.round(np.arange(N) * 0.01 + 0.0014, 5)
    return [HEADER] + [[repr(float(v)) for v in row] for row in values]


def _csv(rows: list[list[str]], delimiter: str = ",", newline: str = "\n") -> str:
    buf = io.StringIO()
    csv.writer(buf, delimiter=delimiter, lineterminator=newline).writerows(rows)
    return buf.getvalue()


def _write(tmp_path: Path, data: str | bytes) -> Path:
    p = tmp_path / "log.csv"
    if isinstance(data, bytes):
        p.write_bytes(data)
    else:
        p.write_text(data, encoding="utf-8", newline="")
    return p


def _same(a: ArmLog, b: ArmLog, *, torque: bool = True) -> None:
    np.testing.assert_array_equal(a.t_s, b.t_s)
    np.testing.assert_array_equal(a.D_mm, b.D_mm)
    np.testing.assert_array_equal(a.imu_pitch_roll_deg, b.imu_pitch_roll_deg)
    assert a.rates_rad_s is not None and b.rates_rad_s is not None
    np.testing.assert_array_equal(a.rates_rad_s, b.rates_rad_s)
    if torque:
        assert a.torque_kgcm is not None and b.torque_kgcm is not None
        np.testing.assert_array_equal(a.torque_kgcm, b.torque_kgcm)


def _reversed_columns(rows: list[list[str]]) -> str:
    return _csv([r[::-1] for r in rows])


def _semicolon_decimal_comma(rows: list[list[str]]) -> str:
    return _csv([rows[0]] + [[c.replace(".", ",") for c in r] for r in rows[1:]], delimiter=";")


def _trailing_empty_columns(rows: list[list[str]]) -> str:
    return _csv([[*r, "", "", ""] for r in rows])


def _text_column(rows: list[list[str]]) -> str:
    return _csv([rows[0] + ["note"]] + [[*r, "pose A, hold"] for r in rows[1:]])


VARIANTS: dict[str, Callable[[list[list[str]]], str | bytes]] = {
    "crlf": lambda rows: _csv(rows, newline="\r\n"),
    "bom+crlf": lambda rows: "\ufeff" + _csv(rows, newline="\r\n"),
    "column order": _reversed_columns,
    "tab, utf-16 (Excel unicode text)": lambda rows: _csv(rows, delimiter="\t", newline="\r\n").encode("utf-16"),
    "semicolon, decimal comma": _semicolon_decimal_comma,
    "trailing empty columns": _trailing_empty_columns,
    "blank lines and padded cells": lambda rows: _csv([rows[0]] + [[f" {c} " for c in r] for r in rows[1:]]).replace(
        "\n", "\n\n", 3
    ),
    "extra text column": _text_column,
    # the authors' .xlsx headers are "name\n(unit)" in one cell; a spreadsheet saves them quoted, over two lines
    "multi-line header cells, semicolon": lambda rows: _csv(
        [[h.replace(" (", "\n(") for h in rows[0]]] + [[c.replace(".", ",") for c in r] for r in rows[1:]], ";"
    ),
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_variant_loads_as_the_plain_file(tmp_path: Path, variant: str) -> None:
    rows = _table()
    plain = load_log(_write(tmp_path, _csv(rows)))
    assert plain.n == N and plain.dropped_rows == 0
    log = load_log(_write(tmp_path, VARIANTS[variant](rows)))
    assert log.n == N and log.dropped_rows == 0
    _same(log, plain)


def test_nan_and_empty_rows_are_dropped_and_counted(tmp_path: Path) -> None:
    rows = _table()
    holed = [list(r) for r in rows]
    holed[5] = ["nan"] * len(HEADER)  # a logger's NaN row
    holed[9][3] = ""  # a missed encoder read
    holed[12][HEADER.index("torque_2 (kg·cm)")] = "NaN"  # optional column, still used: row dropped too
    log = load_log(_write(tmp_path, _csv(holed)))
    keep = np.ones(N, dtype=bool)
    keep[[4, 8, 11]] = False
    assert log.dropped_rows == 3 and log.n == N - 3
    plain = load_log(_write(tmp_path, _csv(rows)))
    _same(log, plain.select(keep))


def test_missing_or_empty_optional_columns(tmp_path: Path) -> None:
    rows = _table()
    torque = [j for j, h in enumerate(HEADER) if h.startswith("torque")]
    without = [[c for j, c in enumerate(r) if j not in torque] for r in rows]
    log = load_log(_write(tmp_path, _csv(without)))
    assert log.torque_kgcm is None and log.n == N
    empty = [r if i == 0 else [("" if j in torque else c) for j, c in enumerate(r)] for i, r in enumerate(rows)]
    log2 = load_log(_write(tmp_path, _csv(empty)))  # exported but never logged: absent, rows kept
    assert log2.torque_kgcm is None and log2.n == N and log2.dropped_rows == 0
    _same(log, log2, torque=False)


def test_last_row_cut_short_is_dropped(tmp_path: Path) -> None:
    rows = _table()
    text = _csv(rows)
    cut = text[: text.rstrip("\n").rfind(",", 0, len(text) - 40)]  # logging stopped mid-line
    log = load_log(_write(tmp_path, cut))
    assert log.n == N - 1 and log.dropped_rows == 1


def _bad_text(rows: list[list[str]]) -> str:
    rows[7][2] = "12.5mm"
    return _csv(rows)


def _ragged(rows: list[list[str]]) -> str:
    rows[3] = rows[3][:-2]
    return _csv(rows)


def _duplicate(rows: list[list[str]]) -> str:
    return _csv([rows[0] + ["length_1 (mm)"]] + [[*r, "0"] for r in rows[1:]])


def _time_backwards(rows: list[list[str]]) -> str:
    rows[20][0] = "0.0"
    return _csv(rows)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (_bad_text, r"line 8: column 'length_2 \(mm\)': not a number: '12.5mm'"),
        (_ragged, rf"line 4: {len(HEADER) - 2} fields, header has {len(HEADER)}"),
        (_duplicate, r"column 'length_1' appears 2 times"),
        (_time_backwards, r"line 21: time column is not non-decreasing"),
        (lambda rows: _csv(rows[:1]), "no data rows"),
        (lambda rows: _csv(rows[1:]), "line 1: no header row"),  # as the authors' data_availability/*.csv
        (lambda rows: _csv([rows[0]] + [["nan"] * len(HEADER)] * 3), "no usable rows"),
        (lambda rows: ",,,\r\n\r\n", "empty file"),
        (lambda rows: b"\x89PNG\r\n\x1a\n\x00\x00\xff\xd8", "not a text CSV"),
    ],
)
def test_unusable_files_are_refused_with_the_line(
    tmp_path: Path, make: Callable[[list[list[str]]], str | bytes], match: str
) -> None:
    p = _write(tmp_path, make(_table()))
    with pytest.raises(LogFormatError, match=match) as exc:
        load_log(p)
    assert exc.value.path == str(p)


def test_authors_map_variants_and_errors(tmp_path: Path) -> None:
    p = tmp_path / "map.csv"
    p.write_text("\ufeffX (cm),Y (cm),Z (cm),Color value (max: 150)\r\n-55,0,-17,2\r\n\r\n-54,0,-16,4\r\n",
                 encoding="utf-8")  # fmt: skip
    assert load_authors_map(p) == {(-55, -17): 2.0, (-54, -16): 4.0}
    p.write_text("a,b\n1,2\n", encoding="utf-8")
    with pytest.raises(LogFormatError, match="no 'x' column"):
        load_authors_map(p)
    p.write_text("X (cm),Y (cm),Z (cm),Color value\n1,0,x,3\n", encoding="utf-8")
    with pytest.raises(LogFormatError, match="line 2"):
        load_authors_map(p)


def test_units_stated_in_the_header_are_converted(tmp_path: Path) -> None:
    rows = _table()
    plain = load_log(_write(tmp_path, _csv(rows)))
    scaled = [list(r) for r in rows]
    units = {"Time (s)": ("Time (ms)", 1e3), "length_3 (mm)": ("length_3 (m)", 1e-3),
             "end2_pitch (degree)": ("end2_pitch (rad)", np.pi / 180.0),
             "end1_wx (rad/s)": ("end1_wx (deg/s)", 180.0 / np.pi)}  # fmt: skip
    for name, (renamed, factor) in units.items():
        j = HEADER.index(name)
        scaled[0][j] = renamed
        for r in scaled[1:]:
            r[j] = repr(float(r[j]) * factor)
    log = load_log(_write(tmp_path, _csv(scaled)))
    np.testing.assert_allclose(log.t_s, plain.t_s, rtol=1e-12)
    np.testing.assert_allclose(log.D_mm, plain.D_mm, rtol=1e-12)
    np.testing.assert_allclose(log.imu_pitch_roll_deg, plain.imu_pitch_roll_deg, rtol=1e-12)
    assert log.rates_rad_s is not None and plain.rates_rad_s is not None
    np.testing.assert_allclose(log.rates_rad_s, plain.rates_rad_s, rtol=1e-12)


def test_an_unknown_unit_is_refused(tmp_path: Path) -> None:
    rows = _table()
    rows[0][0] = "Time (min)"
    with pytest.raises(LogFormatError, match=r"column 'Time \(min\)': unit 'min' not one of s, sec, ms"):
        load_log(_write(tmp_path, _csv(rows)))
