"""The live view's scene (aet_rt/app/live_scene.py): the drawn arm is the forward kinematics' arm."""

from __future__ import annotations

import numpy as np
import pytest

from aet_rt.app.live_scene import SceneBuilder, quaternion_of
from aet_rt.config import load_config
from aet_rt.kinematics import fk
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.so3 import rot_y
from tests.golden.fingerprint import CONFIG


@pytest.fixture(scope="module")
def builder() -> SceneBuilder:
    return SceneBuilder(ArmModel.from_config(load_config(CONFIG)))


def test_the_backbone_passes_through_every_end_disk(builder: SceneBuilder) -> None:
    w = np.array([[0.3, 0.1], [0.5, -0.2], [-0.9, 0.4]])
    poses, points = builder.kinematics(w[None])
    disks = fk.disk_poses(w, builder.lengths)
    np.testing.assert_allclose(poses[0], disks)
    n = len(points[0]) // 3
    np.testing.assert_allclose(points[0][0], 0.0)
    for i in range(3):
        np.testing.assert_allclose(points[0][(i + 1) * n - 1], disks[i, :3, 3], atol=1e-12)


def test_a_quaternion_turns_like_its_matrix() -> None:
    for R in (np.eye(3), rot_y(np.pi), rot_y(0.3) @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])):
        q = quaternion_of(R)
        x, y, z, w = q["x"], q["y"], q["z"], q["w"]
        back = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(back, R, atol=1e-12)


def test_an_unknown_shape_is_deleted_not_left_drawn(builder: SceneBuilder) -> None:
    scene = builder.scene(1.0, np.full((3, 2), np.nan), None, np.zeros((3, 2)))
    assert [e["id"] for e in scene["entities"]] == ["uav", "tip_target"]
    assert [d["id"] for d in scene["deletions"]] == ["arm/desired", "arm/estimate"]


def test_the_desired_shape_comes_back_through_the_motor_map(builder: SceneBuilder) -> None:
    model = ArmModel.from_config(load_config(CONFIG))
    w = np.array([[0.2, -0.1], [0.0, 0.3], [0.1, 0.1]])
    d_m = model.motors_from_shape(w) * 1e-3
    np.testing.assert_allclose(builder.shape_of_tendons(d_m), w, atol=1e-9)
    assert builder.shape_of_tendons(None) is None


def test_the_layout_file_is_what_its_script_writes() -> None:
    import importlib.util

    from tests.golden.fingerprint import ROOT

    path = ROOT / "tools" / "foxglove" / "make_layout.py"
    spec = importlib.util.spec_from_file_location("make_layout", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.OUT.read_text() == module.text()
    for topic in ("/live/arm.estimate.alpha[0]", "/state/uav_estimate.position_m[2]", "/log"):
        assert topic in module.text()
