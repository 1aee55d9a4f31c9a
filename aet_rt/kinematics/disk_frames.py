"""The arm's end-disk frames and centre of mass in plain floats: for the World's arm step and the 100 Hz feed-forward.

The same model as ArmModel.disk_poses / ArmModel.com (the tests compare them), on floats because numpy's per-call
overhead on 3×3 algebra would dominate a physics step. Rotations are row-major 9-tuples (:mod:`aet_rt.kinematics.mat3`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.mat3 import IDENTITY, Mat3, Vec3, mat_mul, mat_vec
from aet_rt.kinematics.model import ArmGeometry
from aet_rt.kinematics.tip_kinematics import section_coefficients

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ArmConstants:
    """An ArmGeometry's numbers as floats, read once (numpy scalar indexing is slow in the step)."""

    lengths: tuple[float, float, float]
    section_mass: tuple[float, float, float]
    disk_mass: tuple[float, float, float]
    tool: Vec3
    tool_mass: float
    total_mass: float

    @classmethod
    def of(cls, g: ArmGeometry) -> ArmConstants:
        def three(x: FloatArray) -> tuple[float, float, float]:
            a, b, c = np.asarray(x, dtype=np.float64).reshape(3).tolist()
            return (a, b, c)

        total = float(g.section_mass_kg.sum() + g.disk_mass_kg.sum()) + g.tool_mass_kg
        return cls(three(g.lengths_m), three(g.section_mass_kg), three(g.disk_mass_kg), three(g.tool_m),
                   float(g.tool_mass_kg), total)  # fmt: skip


def arm_frames_scalar(w: FloatArray | list[float], g: ArmConstants) -> tuple[list[Mat3], list[Vec3], Vec3]:
    """End-disk rotations R_B^{S_i}, positions and the arm's COM in B, as row-major tuples."""
    wf = w if isinstance(w, list) else np.asarray(w, dtype=np.float64).reshape(6).tolist()
    R: Mat3 = IDENTITY
    px = py = pz = 0.0
    rotations: list[Mat3] = []
    positions: list[tuple[float, float, float]] = []
    mx = my = mz = 0.0
    for i in range(3):
        wx, wy = wf[2 * i], wf[2 * i + 1]
        a2, A, B, C, _, _ = section_coefficients(wx, wy)
        L = g.lengths[i]
        cx, cy, cz = mat_vec(R, L * C * wy, -L * C * wx, L * B)  # arc centroid: (1 − A)/a² = C
        m_arc = g.section_mass[i]
        mx, my, mz = mx + m_arc * (px + cx), my + m_arc * (py + cy), mz + m_arc * (pz + cz)
        dx, dy, dz = mat_vec(R, L * B * wy, -L * B * wx, L * A)
        px, py, pz = px + dx, py + dy, pz + dz
        bxy = B * wx * wy
        R = mat_mul(R, (1.0 - B * wy * wy, bxy, A * wy, bxy, 1.0 - B * wx * wx, -A * wx,
                        -A * wy, A * wx, 1.0 - B * a2))  # fmt: skip
        m_disk = g.disk_mass[i]
        mx, my, mz = mx + m_disk * px, my + m_disk * py, mz + m_disk * pz
        rotations.append(R)
        positions.append((px, py, pz))
    tx, ty, tz = mat_vec(R, *g.tool)
    m_tool = g.tool_mass
    mx, my, mz = mx + m_tool * (px + tx), my + m_tool * (py + ty), mz + m_tool * (pz + tz)
    total = g.total_mass
    return rotations, positions, (mx / total, my / total, mz / total)
