"""``aet-workspace``: sample the arm's workspace, write the XOZ map and dexterity (CSV, PNG, JSON) and compare it
with the authors' Fig. 4f map (docs/arm-model.md#workspace-and-dexterity)."""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

from aet_rt.config import ConfigError, load_config
from aet_rt.kinematics import workspace as ws
from aet_rt.kinematics.calibration_errors import LogFormatError
from aet_rt.kinematics.model import ArmModel

AUTHORS_FILE = "6-Figure4f-XOZ_workspace_and_dexterity_rate.csv"
REPO = Path(__file__).resolve().parents[2]

EXPLANATION = (
    "Why the maps differ (KINEMATICS.md §11): equal 0.21 m sections with limits 105/120/132° reproduce the paper's "
    "X/Y bounds (±55 cm) to ~1 cm but overshoot the top of Z by ~4-6 cm (+26 cm vs +20 cm stated, +22 cm in the "
    "authors' map); the authors' map is matched best by a longer first and shorter second section, but their code "
    "and flight logs both say equal sections. Their map is a |Y| < 0.5 cm slice of a 3-D sampling with far fewer "
    "samples per cell; its colour value is a sample count, not a dexterity rate. Near the axis (|X| < 15 cm, "
    "Z -25..0 cm) the authors' map has cells this model does not reach: some are reachable only by rare curled "
    "shapes (position-only least squares finds them), others stay 3-6 cm away from every in-limit shape, i.e. the "
    "authors' map was made with a different geometry than the one stated. "
    "Dexterity here is the share of tip-tangent directions (projected on XOZ) "
    "reached per cell, 5° bins or (360° − largest gap)/360°; near the axis it converges slowly."
)


def find_authors_map(explicit: Path | None) -> Path | None:
    if explicit is not None:
        return explicit if explicit.exists() else None  # a file that exists but cannot be read is an error
    for base in (REPO / ".." / "shared", REPO / ".." / ".." / "shared", Path.cwd() / ".." / "shared"):
        candidate = base / "data" / "authors" / AUTHORS_FILE
        if candidate.is_file():
            return candidate.resolve()
    return None


def _parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="aet-workspace", description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("workspace_out"),
                    help="output directory (default: workspace_out)")
    ap.add_argument("--samples", type=int, default=2_500_000,
                    help="number of sampled shapes, 1000 .. 1e8 (default 2500000)")
    ap.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "vehicle.yaml",
                    help="config with the vehicle's arm geometry (default: configs/vehicle.yaml)")
    ap.add_argument("--authors-map", type=Path, default=None,
                    help=f"path of {AUTHORS_FILE} (default: looked for in shared/data/authors/)")
    ap.add_argument("--section-length-mm", type=float, default=None,
                    help="override all section lengths, 50 .. 500 mm")
    ap.add_argument("--planar", action="store_true", help="bend in the XOZ plane only (planar dexterity)")
    ap.add_argument("--no-fold", action="store_true", help="literal |Y| < 0.5 cm slice instead of axial folding")
    ap.add_argument("--motor-limits", action="store_true", help="also require |D| within the motor travel limit")
    args = ap.parse_args(argv)
    if args.samples < 1000 or args.samples > 100_000_000:
        ap.error("--samples must be within [1000, 1e8]")
    if args.section_length_mm is not None and not 50.0 <= args.section_length_mm <= 500.0:
        ap.error("--section-length-mm must be within [50, 500]")
    return args


# Cells of the reference dexterity table in docs/arm-model.md#workspace-and-dexterity (X, Z in cm).
PROBE_CELLS = ((0, -60), (0, -50), (0, -40), (20, -40), (30, -30), (40, -20), (45, 0), (20, 10), (50, -30))


def _dexterity_summary(m: ws.WorkspaceMap) -> dict[str, object]:
    probes = {}
    for x, z in PROBE_CELLS:
        d = m.dexterity_at(x, z)
        probes[f"{x},{z}"] = None if d is None else {"bins": round(d[0], 3), "sector": round(d[1], 3)}
    return {
        "share_of_cells_sector_ge_50pct": round(float(np.mean(m.dexterity_sector >= 0.5)), 4),
        "share_of_cells_bins_ge_50pct": round(float(np.mean(m.dexterity_bins >= 0.5)), 4),
        "max_sector": round(float(m.dexterity_sector.max()), 4),
        "max_bins": round(float(m.dexterity_bins.max()), 4),
        "at_cells_cm": probes,
        "paper_values_pct": [37.8, 64.3, 85.4],
    }


def _write_csv(path: Path, m: ws.WorkspaceMap) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        out = csv.writer(fh)
        out.writerow(["X (cm)", "Z (cm)", "samples", "dexterity_bins", "dexterity_sector"])
        for row in zip(m.x_cm, m.z_cm, m.samples, m.dexterity_bins, m.dexterity_sector, strict=True):
            out.writerow([int(row[0]), int(row[1]), int(row[2]), f"{row[3]:.4f}", f"{row[4]:.4f}"])


def _grid(cells: dict[tuple[int, int], float], xr: range, zr: range) -> np.ndarray:
    g = np.full((len(zr), len(xr)), np.nan)
    for (x, z), v in cells.items():
        if x in xr and z in zr:
            g[z - zr.start, x - xr.start] = v
    return g


def _write_png(path: Path, m: ws.WorkspaceMap, authors: dict[tuple[int, int], float] | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xr, zr = range(-60, 61), range(-70, 31)
    extent = (xr.start - 0.5, xr.stop - 0.5, zr.start - 0.5, zr.stop - 0.5)
    ours = {(int(x), int(z)): float(d) for x, z, d in zip(m.x_cm, m.z_cm, m.dexterity_sector, strict=True)}
    panels = [("this model: dexterity (sector)", _grid(ours, xr, zr), "viridis")]
    if authors is not None:
        panels.append(("authors' map: colour value (sample count)", _grid(authors, xr, zr), "magma"))
        mine, theirs = set(ours), set(authors)
        overlap = {c: 2.0 for c in mine & theirs} | {c: 1.0 for c in mine - theirs} | {c: 0.0 for c in theirs - mine}
        panels.append(("overlap: 2 both, 1 only ours, 0 only theirs", _grid(overlap, xr, zr), "coolwarm"))
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 5.5), squeeze=False)
    for ax, (title, grid, cmap) in zip(axes[0], panels, strict=True):
        im = ax.imshow(grid, origin="lower", extent=extent, cmap=cmap, aspect="equal")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("X (cm)")
        ax.set_ylabel("Z (cm)")
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    try:
        model = ArmModel.from_config(load_config(args.config))
        authors_path = find_authors_map(args.authors_map)
        authors = ws.load_authors_map(authors_path) if authors_path is not None else None
        args.out.mkdir(parents=True, exist_ok=True)  # before minutes of sampling, not after
    except (ConfigError, LogFormatError) as exc:
        print(f"aet-workspace: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"aet-workspace: --out {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    g = model.geometry
    lengths = g.lengths_m if args.section_length_mm is None else np.full(3, args.section_length_mm / 1000.0)
    motor_filter = None
    if args.motor_limits:

        def motor_filter(w: np.ndarray) -> np.ndarray:
            ok: np.ndarray = np.all(model.check_limits(w).travel_ok, axis=-1)
            return ok

    t0 = time.perf_counter()
    m = ws.xoz_map(
        lengths, g.alpha_max_rad, g.tool_m, args.samples, args.seed,
        fold=not args.no_fold, planar=args.planar, motor_filter=motor_filter,
    )  # fmt: skip
    elapsed = time.perf_counter() - t0
    _write_csv(args.out / "workspace_xoz.csv", m)
    _write_png(args.out / "workspace_xoz.png", m, authors)
    summary: dict[str, object] = {
        "samples": args.samples,
        "shapes_kept": m.n_shapes,
        "section_lengths_m": [float(v) for v in lengths],
        "alpha_max_deg": [float(v) for v in np.degrees(g.alpha_max_rad)],
        "mode": "planar" if args.planar else ("slice |Y|<0.5cm" if args.no_fold else "3-D, folded onto XOZ"),
        "motor_limits": bool(args.motor_limits),
        "map_bounds_cm": m.bounds_cm(),
        "sampled_extent_cm": m.extent_cm,
        "paper_bounds_cm": ws.PAPER_BOUNDS_CM,
        "cells": len(m.x_cm),
        "sampling_s": round(elapsed, 2),
        "dexterity": _dexterity_summary(m),
    }
    if authors is not None:
        xs = [c[0] for c in authors]
        zs = [c[1] for c in authors]
        summary["authors_map"] = str(authors_path)
        summary["authors_bounds_cm"] = {"X": (min(xs), max(xs)), "Z": (min(zs), max(zs))}
        summary["authors_cells"] = len(authors)
        summary["iou_with_authors"] = round(ws.iou(m.cells(), set(authors)), 4)
    else:
        summary["authors_map"] = None
        print("aet-workspace: authors' map not found (use --authors-map); no IoU computed", file=sys.stderr)
    summary["explanation"] = EXPLANATION
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    _print_summary(summary)
    return 0


def _print_summary(s: dict[str, object]) -> None:
    b = s["map_bounds_cm"]
    e = s["sampled_extent_cm"]
    assert isinstance(b, dict) and isinstance(e, dict)
    print(f"shapes: {s['shapes_kept']} ({s['mode']}), cells: {s['cells']}")
    print(f"XOZ map bounds (cm):  X {b['X']}, Z {b['Z']}")
    print(f"sampled extent (cm):  X ({e['X'][0]:.1f}, {e['X'][1]:.1f}), Y ({e['Y'][0]:.1f}, {e['Y'][1]:.1f}), "
          f"Z ({e['Z'][0]:.1f}, {e['Z'][1]:.1f})")  # fmt: skip
    print("paper text (cm):      X, Y (-55, 55), Z (-63, 20)")
    dex = s["dexterity"]
    assert isinstance(dex, dict)
    share = 100 * float(dex["share_of_cells_sector_ge_50pct"])
    print(f"dexterity: max sector {dex['max_sector']:.2f}, bins {dex['max_bins']:.2f}; cells with sector >= 50%: "
          f"{share:.0f}% (the paper quotes 37.8/64.3/85.4% at unnamed points)")  # fmt: skip
    if s.get("authors_map"):
        print(f"authors' map (cm):    {s['authors_bounds_cm']}, IoU with ours: {s['iou_with_authors']}")
    print(s["explanation"])


if __name__ == "__main__":
    raise SystemExit(main())
