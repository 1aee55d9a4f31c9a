"""The authors' CSV loader: real files, column variants, and clear errors for bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aet_rt.kinematics.calibration_errors import LogFormatError
from aet_rt.kinematics.logs import load_log
from tests.external import authors_file

HEADER_4A = (
    ["Time (s)"]
    + [f"length_{k} (mm)" for k in range(1, 7)]
    + [f"end{i}_{a} (degree)" for i in (1, 2, 3) for a in ("pitch", "roll")]
)


def _write(tmp_path: Path, header: list[str], rows: list[list[str]], name: str = "log.csv") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n", encoding="utf-8")
    return p


def test_real_files_both_imu_column_variants() -> None:
    a = load_log(authors_file("1-"))
    assert a.D_mm.shape == (a.n, 6) and a.imu_pitch_roll_deg.shape == (a.n, 3, 2)
    assert a.torque_kgcm is not None and a.rates_rad_s is not None and a.authors_estimate_deg is None
    b = load_log(authors_file("7-"))
    assert b.authors_alpha_beta_deg is not None and b.authors_estimate_deg is not None and b.torque_kgcm is None
    assert np.all(np.diff(b.t_s) > 0)
    # the branch mix-up of the estimate columns is undone: level arm at the start reads (0, 0)
    np.testing.assert_allclose(b.authors_estimate_deg[0], 0.0, atol=1e-4)
    seg = b.select(b.t_s < 10.0)
    assert seg.n < b.n and seg.authors_estimate_deg is not None and seg.authors_estimate_deg.shape == (seg.n, 3, 2)


def test_missing_columns_are_named(tmp_path: Path) -> None:
    header = [h for h in HEADER_4A if not h.startswith(("length_3", "end2_roll"))]
    p = _write(tmp_path, header, [["0"] * len(header)])
    with pytest.raises(LogFormatError) as exc:
        load_log(p)
    assert exc.value.missing == ("length_3", "end2_imu_roll")
    assert "length_3" in str(exc.value) and str(p) in str(exc.value)


def test_tolerant_header_spelling(tmp_path: Path) -> None:
    header = ["\ufeffTime (s)"] + [h.upper().replace(" (", "  (") for h in HEADER_4A[1:]]
    log = load_log(_write(tmp_path, header, [["0"] * 13, ["0.01"] + ["1"] * 12]))
    assert log.n == 2 and log.D_mm[1, 5] == 1.0


@pytest.mark.parametrize(
    ("rows", "match"),
    [
        ([], "no data rows"),
        ([["0"] * 12], "fields"),
        ([["0"] * 12 + ["x"]], "line 2"),
        ([["0"] * 12 + ["nan"]], "non-finite"),
        ([["1"] + ["0"] * 12, ["0.5"] + ["0"] * 12], "non-decreasing"),
    ],
)
def test_bad_rows(tmp_path: Path, rows: list[list[str]], match: str) -> None:
    with pytest.raises(LogFormatError, match=match):
        load_log(_write(tmp_path, HEADER_4A, rows))


def test_unreadable_and_empty(tmp_path: Path) -> None:
    with pytest.raises(LogFormatError, match="cannot read"):
        load_log(tmp_path / "absent.csv")
    (tmp_path / "empty.csv").write_text("", encoding="utf-8")
    with pytest.raises(LogFormatError, match="empty"):
        load_log(tmp_path / "empty.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(LogFormatError):
        load_log(tmp_path / "bin.csv")
