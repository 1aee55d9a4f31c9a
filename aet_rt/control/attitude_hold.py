"""Disk-level attitude hold: an end disk keeps its orientation in the world while the UAV moves (the paper's mode).

A section bends about an in-plane axis only, so its end disk's normal n = R e_z can be set exactly from its base
disk: n = (sin a·k_y, −sin a·k_x, cos a) for bend a about k. The held section is solved in closed form from the
world target, the UAV attitude (from the EKF) and the proximal sections' current shape; the distal sections keep
their own targets and ride along. Per docs/control-and-planning.md#arm-control-cascade, this replaces the length target
of that section, and the tension/speed cascade below is unchanged. Twist about the normal is not controllable (no
torsion in the model).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.kinematics.so3 import rot_x, rot_y, rot_z

FloatArray = NDArray[np.float64]


def disk_normal_target(pitch_rad: float, roll_rad: float, uav_yaw_rad: float) -> FloatArray:
    """World direction of the disk normal for a target in the end-disk IMU's convention (ZYX pitch, roll; yaw from
    the UAV's heading). The IMUs read zero on the straight, hanging arm: R_imu = R_I^S·R_y(π), so n = −R_imu e_z."""
    out: FloatArray = -(rot_z(uav_yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad) @ np.array([0.0, 0.0, 1.0]))
    return out


def hold_disk(model: ArmModel, shape: ArmConfiguration, disk: int, normal_world: FloatArray,
              R_IV: FloatArray) -> tuple[ArmConfiguration, bool]:
    """The shape that points end disk ``disk`` (0-based) along ``normal_world``; (shape, clipped at the limit)."""
    w = np.array(shape.w, dtype=np.float64)
    poses = model.disk_poses(ArmConfiguration(w), frame="V")
    R_V_base = model.T_VB[:3, :3] if disk == 0 else poses[disk - 1, :3, :3]
    m = (np.asarray(R_IV) @ R_V_base).T @ (np.asarray(normal_world) / np.linalg.norm(normal_world))
    s = math.hypot(m[0], m[1])
    bend = math.atan2(s, m[2])
    limit = float(model.geometry.alpha_max_rad[disk])
    clipped = bend > limit
    bend = min(bend, limit)
    if s < 1e-12:  # along the base normal: straight, or (pointing back) a bend in an arbitrary plane
        w[disk] = (0.0, 0.0) if m[2] > 0 else (bend, 0.0)
    else:
        w[disk] = (bend * -m[1] / s, bend * m[0] / s)
    return ArmConfiguration(w), clipped
