"""End-disk truth for the IMUs: what each end disk's IMU would sense at one arm step, from the World's last three
records of the disks' rotations and world positions.

Body rates are the small-angle log of consecutive rotations over dt, specific forces the second difference of
each disk's world position (plus gravity), turned into the IMU's frame. The values are Python floats
(:class:`DiskTruth`); the (3, …) arrays are made only when asked for: the emulated IMUs read floats, 3 × 200 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.mat3 import Mat3, Vec3
from aet_rt.sim.quadrotor import GRAVITY

FloatArray = NDArray[np.float64]
DiskRecord = tuple[list[Mat3], list[Vec3]]  # every disk's R_I^{IMU_i} (row-major) and world position


class DiskTruth(NamedTuple):
    """One end disk's IMU truth as floats, in the IMU's own frame."""

    rotation: Mat3  # R_I^{IMU}, row-major
    rate_rad_s: Vec3
    specific_force_m_s2: Vec3
    position_m: Vec3  # in the world


@dataclass(frozen=True)
class EndDiskTruth:
    """What the three end-disk IMUs would sense at one instant, in each IMU's own frame (index = disk − 1)."""

    time_s: float
    disks: tuple[DiskTruth, ...]

    @classmethod
    def from_arrays(
        cls, time_s: float, rotation: FloatArray, rate: FloatArray, force: FloatArray, position: FloatArray
    ) -> EndDiskTruth:
        """The truth of (3, 3, 3) rotations and (3, 3) rates, specific forces and world positions."""
        rows = zip(rotation.reshape(-1, 9).tolist(), rate.tolist(), force.tolist(), position.tolist(), strict=True)
        return cls(time_s, tuple(DiskTruth(tuple(R), tuple(w), tuple(f), tuple(p)) for R, w, f, p in rows))  # type: ignore[arg-type]

    @cached_property
    def rotation(self) -> FloatArray:
        """(3, 3, 3) R_I^{IMU_i}."""
        return np.array([d.rotation for d in self.disks]).reshape(3, 3, 3)

    @cached_property
    def rate_rad_s(self) -> FloatArray:
        """(3, 3)"""
        return np.array([d.rate_rad_s for d in self.disks])

    @cached_property
    def specific_force_m_s2(self) -> FloatArray:
        """(3, 3)"""
        return np.array([d.specific_force_m_s2 for d in self.disks])

    @cached_property
    def position_m(self) -> FloatArray:
        """(3, 3) in the world."""
        return np.array([d.position_m for d in self.disks])


def end_disk_truth(hist: list[DiskRecord], dt: float, time_s: float) -> EndDiskTruth:
    """The truth at the newest of ``hist`` (newest first, three records ``dt`` apart)."""
    (R, p), (R1, p1), (_, p2) = hist
    k_rate, k_acc = 0.5 / dt, 1.0 / (dt * dt)
    disks: list[DiskTruth] = []
    for i in range(3):
        a, b = R1[i], R[i]
        # vee of the antisymmetric part of R1ᵀR (the small-angle log), / dt
        m21 = a[2] * b[1] + a[5] * b[4] + a[8] * b[7]
        m12 = a[1] * b[2] + a[4] * b[5] + a[7] * b[8]
        m02 = a[0] * b[2] + a[3] * b[5] + a[6] * b[8]
        m20 = a[2] * b[0] + a[5] * b[3] + a[8] * b[6]
        m10 = a[1] * b[0] + a[4] * b[3] + a[7] * b[6]
        m01 = a[0] * b[1] + a[3] * b[4] + a[6] * b[7]
        rate = ((m21 - m12) * k_rate, (m02 - m20) * k_rate, (m10 - m01) * k_rate)
        fx, fy, fz = ((p[i][j] - 2.0 * p1[i][j] + p2[i][j]) * k_acc for j in range(3))
        fz += GRAVITY
        force = (b[0] * fx + b[3] * fy + b[6] * fz, b[1] * fx + b[4] * fy + b[7] * fz,
                 b[2] * fx + b[5] * fy + b[8] * fz)  # fmt: skip
        disks.append(DiskTruth(b, rate, force, p[i]))
    return EndDiskTruth(time_s, tuple(disks))
