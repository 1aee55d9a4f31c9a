from __future__ import annotations

from pathlib import Path

import numpy as np

from aet_rt.config import load_config
from aet_rt.control.attitude_hold import disk_normal_target, hold_disk
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.kinematics.so3 import exp_so3

MODEL = ArmModel.from_config(load_config(Path(__file__).resolve().parents[2] / "configs" / "vehicle.yaml"))


def test_held_disk_keeps_its_world_normal_while_the_uav_tilts() -> None:
    rng = np.random.default_rng(7)
    base = ArmConfiguration.from_alpha_beta(np.array([0.3, 0.2, 0.1]), np.array([0.5, -1.0, 2.0]))
    target = disk_normal_target(np.radians(-15.0), np.radians(10.0), 0.2)
    for disk in range(3):
        for _ in range(20):
            R_IV = exp_so3(rng.normal(size=3) * 0.2)  # the UAV rocks by ~±10°
            shape, clipped = hold_disk(MODEL, base, disk, target, R_IV)
            assert not clipped
            R_I_disk = R_IV @ MODEL.disk_poses(shape, frame="V")[disk, :3, :3]
            assert np.allclose(R_I_disk[:, 2], target, atol=1e-9)
            others = [i for i in range(3) if i != disk]
            assert np.allclose(shape.w[others], base.w[others])


def test_unreachable_normal_is_clipped_at_the_bending_limit() -> None:
    straight = ArmConfiguration(np.zeros((3, 2)))
    shape, clipped = hold_disk(MODEL, straight, 0, np.array([0.0, 0.0, 1.0]), np.eye(3))  # normal straight up
    assert clipped and np.isclose(shape.alpha[0], MODEL.geometry.alpha_max_rad[0])


def test_zero_imu_attitude_is_the_straight_hanging_arm() -> None:
    shape, clipped = hold_disk(MODEL, ArmConfiguration(np.zeros((3, 2))), 2, disk_normal_target(0.0, 0.0, 0.0),
                               np.eye(3))
    assert not clipped and np.allclose(shape.w, 0.0, atol=1e-12)
