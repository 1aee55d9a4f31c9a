"""End-disk attitudes in the IMU convention; the branch-free tilt metric; the authors' estimate columns."""

from __future__ import annotations

import numpy as np
import pytest

from aet_rt.config.calibration import ArmCalibration, ImuMount, SectionCalibration
from aet_rt.kinematics.attitude import (
    end_disk_attitudes,
    gravity_directions,
    gravity_from_pitch_roll,
    imu_rotations,
    tilt_error_deg,
)
from aet_rt.kinematics.calibration_errors import KinematicsInputError
from aet_rt.kinematics.logs import load_log
from aet_rt.kinematics.shape import ArmConfiguration
from tests.external import authors_file


def test_straight_arm_reads_level() -> None:
    att = end_disk_attitudes(ArmConfiguration(np.zeros((3, 2))))
    np.testing.assert_allclose(att, 0.0, atol=1e-12)


def test_section_bend_shows_on_its_disk_and_beyond() -> None:
    w = np.zeros((3, 2))
    w[0] = (0.0, np.radians(30.0))  # section 1 bends about its y axis
    att = end_disk_attitudes(ArmConfiguration(w))
    tilt = np.degrees(np.arccos(gravity_directions(ArmConfiguration(w))[..., 2]))
    np.testing.assert_allclose(tilt, 30.0, atol=1e-9)  # all three disks ride on section 1
    assert abs(att[0, 0]) == pytest.approx(30.0, abs=1e-9) and abs(att[0, 1]) < 1e-9
    w[1] = -w[0]  # section 2 undoes it: disks 2 and 3 level again
    np.testing.assert_allclose(end_disk_attitudes(ArmConfiguration(w))[1:], 0.0, atol=1e-9)


def test_pitch_within_90_and_metric_branch_free() -> None:
    rng = np.random.default_rng(4)
    shapes = ArmConfiguration.from_alpha_beta(rng.uniform(0, 2.2, (500, 3)), rng.uniform(-np.pi, np.pi, (500, 3)))
    att = end_disk_attitudes(shapes)
    assert np.all(np.abs(att[..., 0]) <= 90.0 + 1e-9) and np.all(np.abs(att[..., 1]) <= 180.0 + 1e-9)
    other = np.stack([180.0 - att[..., 0], att[..., 1] + 180.0], axis=-1)  # the other ZYX branch, same rotation
    np.testing.assert_allclose(tilt_error_deg(att, other), 0.0, atol=1e-6)
    # the Euler angles reproduce the modelled gravity direction
    np.testing.assert_allclose(gravity_from_pitch_roll(att), gravity_directions(shapes), atol=1e-12)


def test_imu_mount_rotates_reading() -> None:
    cal = ArmCalibration(
        sections=(SectionCalibration(imu_mount=ImuMount(tilt_x_deg=3.0)), SectionCalibration(), SectionCalibration())
    )
    att = end_disk_attitudes(ArmConfiguration(np.zeros((3, 2))), cal)
    tilt = np.arccos(gravity_directions(ArmConfiguration(np.zeros((3, 2))), cal)[0, 2])
    assert np.degrees(tilt) == pytest.approx(3.0)
    np.testing.assert_allclose(att[1:], 0.0, atol=1e-12)
    assert np.allclose(np.linalg.det(imu_rotations(ArmConfiguration(np.zeros((3, 2))), cal)), 1.0)


def test_reproduces_authors_estimate_columns() -> None:
    """Their (α, β) through our model give their logged end-disk estimate (after their branch mix-up)."""
    log = load_log(authors_file("7-"))
    assert log.authors_alpha_beta_deg is not None and log.authors_estimate_deg is not None
    ab = np.radians(log.authors_alpha_beta_deg)
    ours = end_disk_attitudes(ArmConfiguration.from_alpha_beta(ab[..., 0], ab[..., 1] - np.pi))
    est = log.authors_estimate_deg
    assert np.max(tilt_error_deg(ours, est)) < 0.002  # the columns carry ~5 digits
    assert np.max(np.abs(ours[..., 0] - est[..., 0])) < 0.001
    # ... and so their figure against the IMUs (data/authors/README.md: 2.5 / 3.2 / 3.9°)
    err = tilt_error_deg(ours, log.imu_pitch_roll_deg).mean(axis=0)
    np.testing.assert_allclose(err, [2.51, 3.24, 3.86], atol=0.01)
    # without the R_y(π) flip of the base the same columns are far off
    flipped = end_disk_attitudes(ArmConfiguration.from_alpha_beta(ab[..., 0], ab[..., 1] - np.pi), base=np.eye(3))
    assert np.all(tilt_error_deg(flipped, est).mean(axis=0) > 90.0)


def test_bad_inputs() -> None:
    with pytest.raises(KinematicsInputError):
        end_disk_attitudes(ArmConfiguration(np.full((3, 2), np.nan)))
    with pytest.raises(KinematicsInputError):
        end_disk_attitudes(ArmConfiguration(np.zeros((3, 2))), base=np.eye(2))
    with pytest.raises(KinematicsInputError):
        tilt_error_deg(np.zeros((3, 3)), np.zeros((3, 3)))
