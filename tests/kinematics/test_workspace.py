"""Workspace sampling and dexterity (KINEMATICS.md §11) and the aet-workspace CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from aet_rt.kinematics import workspace as ws
from aet_rt.kinematics.workspace_cli import AUTHORS_FILE, main
from tests.external import require_authors

L = np.full(3, 0.21)
AMAX = np.radians([105.0, 120.0, 132.0])


@pytest.fixture(scope="module")
def xoz() -> ws.WorkspaceMap:
    return ws.xoz_map(L, AMAX, np.zeros(3), 300_000, seed=1)


def test_bounds_match_the_note(xoz: ws.WorkspaceMap) -> None:
    b = xoz.bounds_cm()
    assert 54 <= b["X"][1] <= 57 and b["X"][0] == -b["X"][1]  # mirrored fold: symmetric
    assert b["Z"][0] == -63  # straight arm, 3 × 0.21 m
    assert 24 <= b["Z"][1] <= 27  # the note: +26 cm (paper text +20)
    assert -57 < xoz.extent_cm["Y"][0] < -53 and 53 < xoz.extent_cm["Y"][1] < 57


def test_iou_with_authors_map(xoz: ws.WorkspaceMap) -> None:
    path = require_authors(AUTHORS_FILE)
    authors = ws.load_authors_map(path)
    assert len(authors) > 7000
    assert 0.75 < ws.iou(xoz.cells(), set(authors)) < 0.95


def test_fold_and_slice_agree_where_the_slice_has_samples() -> None:
    folded = ws.xoz_map(L, AMAX, np.zeros(3), 200_000, seed=2)
    sliced = ws.xoz_map(L, AMAX, np.zeros(3), 200_000, seed=2, fold=False)
    # Every sliced cell lies in the folded map (same set; the slice keeps the 10 % planar samples and ~2 % of the
    # rest, the fold keeps every sample twice).
    missing = sliced.cells() - folded.cells()
    assert len(missing) <= 0.01 * len(sliced.cells())
    assert sliced.samples.sum() < folded.samples.sum() / 10
    assert len(sliced.cells()) < len(folded.cells())


def test_planar_tips_lie_in_the_plane() -> None:
    rng = np.random.default_rng(3)
    w = ws.sample_shapes(AMAX, 1000, rng, planar=True)
    p, _ = ws.tips_in_map_frame(w, L, np.zeros(3))
    assert np.abs(p[:, 1]).max() < 1e-15
    assert np.all(np.hypot(w[..., 0], w[..., 1]) <= AMAX + 1e-12)


def test_dexterity_measures() -> None:
    cell = np.array([0] * 360 + [1] * 10 + [2])
    psi = np.concatenate([np.radians(np.arange(360) - 179.5), np.radians(np.linspace(0, 90, 10)), [0.0]])
    bins, sector = ws._dexterity(cell, psi, 3)
    assert bins[0] == 1.0 and sector[0] == pytest.approx(1 - 1 / 360)
    assert sector[1] == pytest.approx(0.25) and 2 / 72 <= bins[1] <= 20 / 72
    assert sector[2] == 0.0 and bins[2] == 1 / 72


def test_cli_writes_outputs(tmp_path: Path) -> None:
    assert main(["--out", str(tmp_path), "--samples", "20000", "--seed", "4"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["paper_bounds_cm"]["Z"] == [-63.0, 20.0]
    assert (tmp_path / "workspace_xoz.png").stat().st_size > 10_000
    header = (tmp_path / "workspace_xoz.csv").read_text().splitlines()[0]
    assert header.startswith("X (cm),Z (cm),samples")


def test_cli_without_authors_map_and_bad_args(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "none.csv"
    assert main(["--out", str(tmp_path), "--samples", "5000", "--authors-map", str(missing), "--planar"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["authors_map"] is None and "iou_with_authors" not in summary
    assert "not found" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--samples", "10"])
    assert main(["--out", str(tmp_path), "--config", str(missing), "--samples", "5000"]) == 2


def test_columnwise_tips_equal_fk() -> None:
    from aet_rt.kinematics import fk

    rng = np.random.default_rng(5)
    lengths, tool = np.array([0.2, 0.21, 0.22]), np.array([0.01, -0.02, 0.03])
    w = ws.sample_shapes(AMAX, 2000, rng)
    w[:10] *= 1e-6  # series branch
    p, z = ws.tips_in_map_frame(w, lengths, tool)
    T = fk.tip_pose(w, lengths, tool)
    flip = np.array([-1.0, 1.0, -1.0])
    assert np.abs(p - T[:, :3, 3] * flip).max() < 1e-14 and np.abs(z - T[:, :3, 2] * flip).max() < 1e-14


def test_planar_dexterity_reproduces_the_note() -> None:
    """KINEMATICS.md §11 planar table (60 M samples): the sector measure converges fast, bins from below."""
    m = ws.xoz_map(L, AMAX, np.zeros(3), 600_000, seed=3, planar=True)
    table = {
        (0, -60): (35, 33), (0, -50): (56, 66), (0, -40): (36, 52), (20, -40): (42, 66), (30, -30): (28, 27),
        (40, -20): (50, 49), (45, 0): (50, 49), (20, 10): (24, 21), (50, -30): (26, 24),
    }  # fmt: skip
    for cell, (bins_pct, sector_pct) in table.items():
        got = m.dexterity_at(*cell)
        assert got is not None
        assert abs(100 * got[1] - sector_pct) <= 4, cell
        assert 100 * got[0] <= bins_pct + 2, cell
