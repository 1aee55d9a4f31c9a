"""End-disk attitudes of the modelled arm, in the convention of the end-disk IMUs (WitMotion ZYX pitch/roll).

Frames (docs/arm-model.md#frames; checked against data/authors/7-Figure5a): the base disk hangs with R_I^B = R_y(π)
(z_B down) and each IMU sits on its end disk turned by R_y(π) (its z up when the arm hangs straight), times a
small calibrated mounting rotation. So R_I^{IMU_i} = R_I^B · R_B^{S_i} · Exp(μ_i) · R_y(π), and the IMU's
pitch/roll are the ZYX Euler angles of that rotation (pitch within ±90°). Compare attitudes by the branch-free
gravity direction u = Rᵀe_z (:func:`tilt_error_deg`), never by the Euler angles.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from aet_rt.config.calibration import ArmCalibration, ImuMount
from aet_rt.kinematics.calibration_errors import KinematicsInputError
from aet_rt.kinematics.shape import N_SECTIONS, ArmConfiguration
from aet_rt.kinematics.so3 import angle_between, exp_so3, gravity_in_disk, rot_y, section_rotation, zyx_pitch_roll

FloatArray = NDArray[np.float64]

BASE_HANGING = rot_y(np.pi)
IMU_FLIP = rot_y(np.pi)


def disk_rotations(shape: ArmConfiguration) -> FloatArray:
    """R_B^{S_i} of the three end disks, shape (..., 3, 3, 3) (disk index, then the 3×3 matrix)."""
    if not np.all(np.isfinite(shape.w)):
        raise KinematicsInputError("shape", "contains NaN or inf")
    R = section_rotation(shape.w)
    out = np.empty_like(R)
    acc = np.broadcast_to(np.eye(3), (*R.shape[:-3], 3, 3))
    for i in range(N_SECTIONS):
        acc = acc @ R[..., i, :, :]
        out[..., i, :, :] = acc
    return out


def mount_rotation(mount: ImuMount) -> FloatArray:
    """Exp(μ)·R_y(π): disk frame → IMU frame."""
    mu = np.radians([mount.tilt_x_deg, mount.tilt_y_deg, mount.yaw_deg])
    out: FloatArray = exp_so3(mu) @ IMU_FLIP
    return out


def imu_rotations(
    shape: ArmConfiguration, calibration: ArmCalibration | None = None, base: FloatArray | None = None
) -> FloatArray:
    """R_I^{IMU_i}, shape (..., 3, 3, 3); ``base`` = R_I^B (default: the bench stand, hanging level)."""
    cal = calibration or ArmCalibration()
    R_IB = BASE_HANGING if base is None else np.asarray(base, dtype=np.float64)
    if R_IB.shape[-2:] != (3, 3):
        raise KinematicsInputError("base", f"must be a rotation (..., 3, 3), got {R_IB.shape}")
    mounts = np.stack([mount_rotation(sec.imu_mount) for sec in cal.sections])  # (3, 3, 3)
    out: FloatArray = R_IB[..., None, :, :] @ disk_rotations(shape) @ mounts
    return out


def end_disk_attitudes(
    shape: ArmConfiguration, calibration: ArmCalibration | None = None, base: FloatArray | None = None
) -> FloatArray:
    """Pitch and roll (degrees, IMU convention: ZYX, pitch within ±90°) of each end disk, shape (..., 3, 2)."""
    pitch, roll = zyx_pitch_roll(imu_rotations(shape, calibration, base))
    out: FloatArray = np.degrees(np.stack([pitch, roll], axis=-1))
    return out


def gravity_directions(
    shape: ArmConfiguration, calibration: ArmCalibration | None = None, base: FloatArray | None = None
) -> FloatArray:
    """u = Rᵀe_z (gravity-up direction in each IMU frame), shape (..., 3, 3): the branch-free tilt."""
    R = imu_rotations(shape, calibration, base)
    out: FloatArray = R[..., 2, :]  # row 3 of R = Rᵀ e_z
    return out


def gravity_from_pitch_roll(pitch_roll_deg: FloatArray) -> FloatArray:
    """u from ZYX pitch/roll in degrees, shape (..., 2) → (..., 3)."""
    pr = np.radians(np.asarray(pitch_roll_deg, dtype=np.float64))
    if pr.shape[-1:] != (2,):
        raise KinematicsInputError("pitch_roll_deg", f"last axis must hold (pitch, roll), got {pr.shape}")
    return gravity_in_disk(pr[..., 0], pr[..., 1])


def tilt_error_deg(a_pitch_roll_deg: FloatArray, b_pitch_roll_deg: FloatArray) -> FloatArray:
    """Angle (degrees) between the gravity directions of two pitch/roll sets (branch- and yaw-free)."""
    out: FloatArray = np.degrees(
        angle_between(gravity_from_pitch_roll(a_pitch_roll_deg), gravity_from_pitch_roll(b_pitch_roll_deg))
    )
    return out
