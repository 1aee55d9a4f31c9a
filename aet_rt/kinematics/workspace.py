"""Workspace and dexterity of the arm in the XOZ plane (docs/arm-model.md#workspace-and-dexterity; paper Fig. 4f).

Frame of the map: base disk at the origin, Z up, the arm hanging along −Z (X = −x_B, Y = y_B, Z = −z_B, i.e. the
UAV frame V shifted by the base offset). Shapes are sampled within the bending disks (β uniform, α uniform in
[0, α_max,i] or biased to the limits, see :func:`sample_shapes`), optionally also within the motor travel limit.

The bending limits are disks, so a common offset of every β rotates the whole arm about z_B: the workspace and the
distribution of sampled tips are exactly axisymmetric. Each sample is therefore *folded* into the XOZ plane (rotated
about Z onto X ≥ 0, and mirrored onto X ≤ 0). That covers the same cells as the paper's |Y| < 0.5 cm slice (whose
per-cell counts are the folded ones divided by ~2π|X|/1 cm) but puts every sample into the map instead of ~2 % of
them. ``fold=False`` keeps the literal slice.

Dexterity rate of a 1 cm cell: the share of tool directions (the tip tangent projected on XOZ, angle ψ) reached
by the shapes whose tip lies in the cell, as 5° bins covered / 72 ("bins") or (360° − largest gap)/360° ("sector").
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.calibration_errors import LogFormatError
from aet_rt.kinematics.so3 import FloatArray

IntArray = NDArray[np.int64]

CELL_M = 0.01
SLICE_HALF_WIDTH_M = 0.005
DIRECTION_BINS = 72
PAPER_BOUNDS_CM = {"X": (-55.0, 55.0), "Y": (-55.0, 55.0), "Z": (-63.0, 20.0)}


@dataclass(frozen=True, slots=True)
class WorkspaceMap:
    """Occupied 1 cm cells of the XOZ map (cell centres in cm) with sample counts and dexterity rates."""

    x_cm: IntArray
    z_cm: IntArray
    samples: IntArray
    dexterity_bins: FloatArray
    dexterity_sector: FloatArray
    n_shapes: int
    extent_cm: dict[str, tuple[float, float]]  # of all sampled tips (3-D), before slicing

    def cells(self) -> set[tuple[int, int]]:
        return set(zip(self.x_cm.tolist(), self.z_cm.tolist(), strict=True))

    def bounds_cm(self) -> dict[str, tuple[float, float]]:
        x, z = self.x_cm, self.z_cm
        return {"X": (float(x.min()), float(x.max())), "Z": (float(z.min()), float(z.max()))}

    def dexterity_at(self, x_cm: int, z_cm: int) -> tuple[float, float] | None:
        hit = np.flatnonzero((self.x_cm == x_cm) & (self.z_cm == z_cm))
        if hit.size == 0:
            return None
        return float(self.dexterity_bins[hit[0]]), float(self.dexterity_sector[hit[0]])


def sample_shapes(
    alpha_max: FloatArray,
    n: int,
    rng: np.random.Generator,
    planar: bool = False,
    edge_share: float = 0.5,
    planar_share: float = 0.1,
) -> FloatArray:
    """Configurations w (n, 3, 2) within the bending disks; ``planar`` bends every section in the x_B z_B plane.

    A share ``edge_share`` of the samples has α biased towards the limits (α = α_max(1 − (1 − u)³)): the curled
    shapes that reach the rim and the region near the axis are rare under uniform α. Occupancy and the
    direction-coverage dexterity are set measures, so the bias only speeds up their convergence. A share
    ``planar_share`` bends in the x_B z_B plane: 3-D samples almost never land within 0.5 cm of the axis
    (the density of tip radii vanishes at r = 0), planar ones fill the X = 0 column.
    """
    u = rng.uniform(0.0, 1.0, size=(n, 3))
    edge = rng.uniform(size=(n, 1)) < edge_share
    alpha = np.where(edge, 1.0 - (1.0 - u) ** 3, u) * np.asarray(alpha_max)
    in_plane = np.full((n, 1), True) if planar else rng.uniform(size=(n, 1)) < planar_share
    signs = np.where(rng.uniform(size=(n, 3)) < 0.5, np.pi / 2, -np.pi / 2)
    beta = np.where(in_plane, signs, rng.uniform(-np.pi, np.pi, size=(n, 3)))
    return np.stack([-alpha * np.cos(beta), alpha * np.sin(beta)], axis=-1)


def _section_coefficients(wx: FloatArray, wy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A = sin a / a and B = (1 − cos a)/a² = 2 sin²(a/2)/a², with their series below 1e-3 rad."""
    a = np.hypot(wx, wy)
    small = a < 1e-3
    safe = np.where(small, 1.0, a)
    half = np.sin(0.5 * safe)
    a2 = a * a
    A = np.where(small, 1.0 - a2 / 6.0, np.sin(safe) / safe)
    B = np.where(small, 0.5 - a2 / 24.0, 2.0 * half * half / (safe * safe))
    return A, B


def _rotate(
    wx: FloatArray, wy: FloatArray, A: FloatArray, B: FloatArray, v: tuple[FloatArray, ...]
) -> list[FloatArray]:
    """exp([w]×) v = v + A (w × v) + B w × (w × v) for w = (wx, wy, 0), column-wise."""
    vx, vy, vz = v
    cx, cy, cz = wy * vz, -wx * vz, wx * vy - wy * vx
    return [vx + A * cx + B * (wy * cz), vy + A * cy - B * (wx * cz), vz + A * cz + B * (wx * cy - wy * cx)]


def tips_in_map_frame(w: FloatArray, lengths: FloatArray, tool: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Tip positions and tool axes (n, 3) in the map frame (X = −x_B, Y = y_B, Z = −z_B).

    Column-wise Rodrigues products from the tip back to the base (p = p1 + R1(p2 + R2(p3 + R3 tool)),
    z = R1 R2 R3 e_z), not 4×4 poses: the least work per sample at millions of samples; the same
    model as :func:`aet_rt.kinematics.fk.tip_pose` (a test compares them).
    """
    n = w.shape[0]
    pos: tuple[FloatArray, ...] = tuple(np.full(n, float(c)) for c in tool)
    axis: tuple[FloatArray, ...] = (np.zeros(n), np.zeros(n), np.ones(n))
    for i in (2, 1, 0):
        wx, wy = w[:, i, 0], w[:, i, 1]
        A, B = _section_coefficients(wx, wy)
        L = float(lengths[i])
        rp = _rotate(wx, wy, A, B, pos)
        pos = (rp[0] + L * B * wy, rp[1] - L * B * wx, rp[2] + L * A)
        axis = tuple(_rotate(wx, wy, A, B, axis))
    return np.stack([-pos[0], pos[1], -pos[2]], axis=1), np.stack([-axis[0], axis[1], -axis[2]], axis=1)


def _fold(p: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rotate each sample about Z into the XOZ plane (X ≥ 0), and add its mirror image (X ≤ 0): X, Z, ψ."""
    phi = np.arctan2(p[:, 1], p[:, 0])
    c, s = np.cos(phi), np.sin(phi)
    r = np.hypot(p[:, 0], p[:, 1])
    tx = c * t[:, 0] + s * t[:, 1]
    psi = np.arctan2(tx, t[:, 2])
    return np.concatenate([r, -r]), np.concatenate([p[:, 2], p[:, 2]]), np.concatenate([psi, -psi])


def _dexterity(cell: IntArray, psi: FloatArray, n_cells: int) -> tuple[FloatArray, FloatArray]:
    """Per-cell share of 5° direction bins covered, and (2π − largest angular gap)/2π."""
    b = np.clip(((psi + np.pi) / (2 * np.pi) * DIRECTION_BINS).astype(np.int64), 0, DIRECTION_BINS - 1)
    covered = np.unique(cell * DIRECTION_BINS + b) // DIRECTION_BINS
    bins = np.bincount(covered, minlength=n_cells) / DIRECTION_BINS
    order = np.lexsort((psi, cell))
    cs, ps = cell[order], psi[order]
    starts = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]])
    gaps = np.diff(ps, append=np.inf)
    gaps[np.r_[starts[1:] - 1, len(ps) - 1]] = -np.inf  # no gap across cells
    largest = np.maximum.reduceat(gaps, starts)
    ends = np.r_[starts[1:] - 1, len(ps) - 1]
    wrap = ps[starts] + 2 * np.pi - ps[ends]
    largest = np.maximum(largest, wrap)
    sector = np.zeros(n_cells)
    sector[cs[starts]] = np.clip(1.0 - largest / (2 * np.pi), 0.0, 1.0)
    return bins, sector


def xoz_map(
    lengths: FloatArray,
    alpha_max: FloatArray,
    tool: FloatArray,
    n: int,
    seed: int = 0,
    *,
    fold: bool = True,
    planar: bool = False,
    motor_filter: object = None,
    chunk: int = 200_000,
) -> WorkspaceMap:
    """Sample ``n`` shapes and build the XOZ map. ``motor_filter(w) -> bool mask`` drops shapes (e.g. travel)."""
    rng = np.random.default_rng(seed)
    xs, zs, psis = [], [], []
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    kept = 0
    for start in range(0, n, chunk):
        w = sample_shapes(alpha_max, min(chunk, n - start), rng, planar)
        if callable(motor_filter):
            w = w[np.asarray(motor_filter(w), dtype=bool)]
        kept += len(w)
        p, t = tips_in_map_frame(w, lengths, tool)
        if len(p):
            lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
        if fold and not planar:
            x, z, psi = _fold(p, t)
        else:
            keep = np.abs(p[:, 1]) < SLICE_HALF_WIDTH_M
            x, z, psi = p[keep, 0], p[keep, 2], np.arctan2(t[keep, 0], t[keep, 2])
        xs.append(x)
        zs.append(z)
        psis.append(psi)
    X, Z, psi = np.concatenate(xs), np.concatenate(zs), np.concatenate(psis)
    xc = np.round(X / CELL_M).astype(np.int64)
    zc = np.round(Z / CELL_M).astype(np.int64)
    # One int64 key per cell (np.unique over rows sorts whole rows); |X|, |Z| < 5 m by construction.
    code, cell, counts = np.unique((xc + 500) * 1000 + (zc + 500), return_inverse=True, return_counts=True)
    keys = np.stack([code // 1000 - 500, code % 1000 - 500], axis=1)
    bins, sector = _dexterity(cell.reshape(-1), psi, len(code))
    extent = {ax: (float(lo[i] * 100), float(hi[i] * 100)) for i, ax in enumerate("XYZ")}
    return WorkspaceMap(keys[:, 0], keys[:, 1], counts, bins, sector, kept, extent)


def load_authors_map(path: Path) -> dict[tuple[int, int], float]:
    """The authors' Fig. 4f CSV: (X, Z) cells (cm) of the Y = 0 slice → their colour value (a sample count).

    :class:`LogFormatError` (file and line) for an unreadable file, missing columns or a non-numeric cell."""
    out: dict[tuple[int, int], float] = {}
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = [h.strip() for h in next(reader, [])]
            ix, iz, iv = (_column(path, header, name) for name in ("x", "z", "color"))
            for row in reader:
                if not any(c.strip() for c in row):
                    continue
                try:
                    out[(round(float(row[ix])), round(float(row[iz])))] = float(row[iv])
                except (ValueError, IndexError):
                    raise LogFormatError(str(path), f"line {reader.line_num}: not an X, Z, colour row: {row}") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise LogFormatError(str(path), f"cannot read: {exc}") from None
    if not out:
        raise LogFormatError(str(path), "no data rows")
    return out


def _column(path: Path, header: list[str], name: str) -> int:
    for i, h in enumerate(header):
        if h.lower() == name or h.lower().startswith((name + " ", name + "(")):
            return i
    raise LogFormatError(str(path), f"no {name!r} column in the header {header}", (name,))


def iou(a: set[tuple[int, int]], b: set[tuple[int, int]]) -> float:
    union = a | b
    return len(a & b) / len(union) if union else 1.0
