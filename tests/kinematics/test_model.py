"""ArmModel from configs/vehicle.yaml: frames, tendons (§3–4), COM (§5), motors, limits, input validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aet_rt.config import ConfigError, load_config, validate_tree
from aet_rt.kinematics import fk
from aet_rt.kinematics.errors import KinematicsInputError
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return ArmModel.from_config(load_config(ROOT / "configs" / "vehicle.yaml"))


def _random_shapes(model: ArmModel, n: int, seed: int = 0) -> ArmConfiguration:
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(0, 1, size=(n, 3)) * model.geometry.alpha_max_rad
    return ArmConfiguration.from_alpha_beta(alpha, rng.uniform(-np.pi, np.pi, size=(n, 3)))


def test_from_config_is_si_and_matches_yaml(model: ArmModel) -> None:
    g = model.geometry
    assert np.allclose(g.lengths_m, 0.211) and np.allclose(g.radii_m, 0.025)
    assert np.allclose(np.degrees(g.alpha_max_rad), [105, 120, 132])
    assert g.base_offset_m == pytest.approx(0.14)
    assert 0.150 < model.mass_kg < 0.160  # the 155 g torso


def test_config_refuses_bad_numbers_by_name() -> None:
    tree = {"vehicle": {"arm": {"sections": [{"alpha_max_deg": 200.0}, {}, {}]}}}
    with pytest.raises(ConfigError) as exc:
        validate_tree(tree)
    assert "vehicle.arm.sections[0].alpha_max_deg" in str(exc.value)
    with pytest.raises(ConfigError, match="unknown key"):
        validate_tree({"vehicle": {"motors": {"travel_limit_m": 0.06}}})


def test_straight_arm_in_base_and_uav_frames(model: ArmModel) -> None:
    total = float(model.geometry.lengths_m.sum())
    T_B = model.tip_pose(np.zeros((3, 2)))
    T_V = model.tip_pose(np.zeros((3, 2)), frame="V")
    assert np.allclose(T_B[:3, 3], [0, 0, total], atol=1e-15)
    assert np.allclose(T_V[:3, 3], [0, 0, -(total + model.geometry.base_offset_m)], atol=1e-15)
    assert np.allclose(T_V[:3, 2], [0, 0, -1])  # the tool axis hangs down
    assert model.disk_poses(_random_shapes(model, 5)).shape == (5, 3, 4, 4)


def test_tendon_lengths_round_trip_and_layout(model: ArmModel) -> None:
    shapes = _random_shapes(model, 10_000, seed=1)
    lengths = model.tendon_lengths(shapes)
    back = model.shape_from_tendon_lengths(lengths)
    big = shapes.alpha > 1e-3
    # KINEMATICS.md §4: max error 1.3e-15 rad in α, 2.8e-13 rad in β (α > 1e-3) over 10⁴ samples.
    assert np.abs(back.alpha - shapes.alpha).max() < 1e-14
    dbeta = np.angle(np.exp(1j * (back.beta - shapes.beta)))
    assert np.abs(dbeta[big]).max() < 1e-12
    assert np.abs(back.w - shapes.w).max() < 1e-14
    # t1 at +y: bending towards +y (β = 0) shortens t1 and lengthens t3 (KINEMATICS.md §3).
    l = model.tendon_lengths(ArmConfiguration.from_alpha_beta(np.array([0.5, 0, 0]), np.zeros(3)))
    assert l[0, 0] < model.geometry.lengths_m[0] < l[0, 2] and np.isclose(l[0, 1], l[0, 3])
    # Near α = 0, β is ill-conditioned but w survives exactly.
    tiny = ArmConfiguration(np.full((3, 2), 1e-12))
    assert np.abs(model.shape_from_tendon_lengths(model.tendon_lengths(tiny)).w - tiny.w).max() < 1e-15


def test_printed_eq5_beta_is_constant(model: ArmModel) -> None:
    """(l1 − l3)/(L − l1) ≡ −2 under eq. (4): the paper's β formula cannot be used."""
    shapes = _random_shapes(model, 100, seed=2)
    l = model.tendon_lengths(shapes)
    L = model.geometry.lengths_m
    assert np.allclose((l[..., 0] - l[..., 2]) / (L - l[..., 0]), -2.0)


def test_arc_centroid_limits_and_chord_midpoint_error() -> None:
    L = np.full(3, 0.21)
    c0 = fk.arc_centroids(np.full((3, 2), 1e-9), L)
    assert np.allclose(c0, [0, 0, 0.105], atol=1e-10)
    assert np.allclose(fk.arc_centroids(np.zeros((3, 2)), L), [0, 0, 0.105], atol=0)
    errs = []
    for deg in (30, 60, 90, 120):
        w = np.array([[-np.radians(deg), 0.0]] * 3)
        errs.append(1e3 * np.linalg.norm(fk.arc_centroids(w, L)[0] - fk.chord_midpoints(w, L)[0]))
    assert np.round(errs).tolist() == [9, 18, 26, 33]


def test_arc_centroid_equals_average_over_the_arc() -> None:
    rng = np.random.default_rng(3)
    L = np.full(3, 0.21)
    w = rng.normal(size=(3, 2))
    t = (np.arange(4000) + 0.5) / 4000  # midpoint rule over the arc parameter
    sub = fk.section_transforms(t[:, None, None] * w, t[:, None] * L)[..., :3, 3]
    assert np.allclose(sub.mean(axis=0), fk.arc_centroids(w, L), atol=1e-8)


def test_com_and_moment(model: ArmModel) -> None:
    g = model.geometry
    straight = np.zeros((3, 2))
    c = model.com(straight)
    L = float(g.lengths_m[0])
    z = (g.section_mass_kg @ (L * np.arange(3) + L / 2) + g.disk_mass_kg @ (L * np.arange(1, 4))) / model.mass_kg
    assert np.allclose(c, [0, 0, z])
    assert np.allclose(model.com_moment(straight), 0, atol=1e-15)
    # Tilting the UAV by θ about x moves the hanging COM sideways: |τ| = m g (d + z) sin θ.
    th = 0.1
    R = np.array([[1, 0, 0], [0, np.cos(th), -np.sin(th)], [0, np.sin(th), np.cos(th)]])
    tau = model.com_moment(straight, R)
    assert np.linalg.norm(tau) == pytest.approx(model.mass_kg * 9.80665 * (g.base_offset_m + z) * np.sin(th))
    shapes = _random_shapes(model, 4, seed=4)
    assert model.com_moment(shapes).shape == (4, 3)
    assert np.allclose(model.com(shapes)[2], model.com(shapes.w[2]))
    assert model.newton_metres_to_kg_cm(np.array(0.0980665)) == pytest.approx(1.0)


def test_motor_map_round_trip_and_limits(model: ArmModel) -> None:
    shapes = _random_shapes(model, 200, seed=5)
    D = model.motors_from_shape(shapes)
    assert D.shape == (200, 6)
    assert np.allclose(model.shape_from_motors(D).w, shapes.w, atol=1e-12)
    rep = model.check_limits(shapes.w[0], D_rate=np.array([0, 0, 0, 0, 0, 11.0]))
    assert rep.speed_ok is not None and not rep.speed_ok[5] and not rep.ok
    over = ArmConfiguration.from_alpha_beta(model.geometry.alpha_max_rad * 1.1, np.array([0.3, 1.0, -2.0]))
    rep = model.check_limits(over)
    assert not np.any(rep.bending_ok) and len(rep.violations()) >= 3
    back = model.project_to_limits(over)
    assert np.allclose(back.alpha, model.geometry.alpha_max_rad) and np.allclose(back.beta, over.beta)
    inside = ArmConfiguration.from_alpha_beta(np.radians([5.0, 5.0, 5.0]), np.zeros(3))
    assert model.check_limits(inside).ok
    batch = model.check_limits(shapes)
    assert batch.ok.shape == (200,) and batch.bending_ok.all()


def test_end_disk_attitudes_shape(model: ArmModel) -> None:
    assert np.allclose(model.end_disk_attitudes(np.zeros((3, 2))), 0.0, atol=1e-9)
    assert model.end_disk_attitudes(_random_shapes(model, 6)).shape == (6, 3, 2)


@pytest.mark.parametrize(
    "bad",
    [np.full((3, 2), np.nan), np.zeros((3, 3)), np.zeros(5), "abc", np.array([[np.inf, 0], [0, 0], [0, 0]])],
)
def test_bad_shapes_raise_typed_errors(model: ArmModel, bad: object) -> None:
    with pytest.raises(KinematicsInputError):
        model.tip_pose(bad)  # type: ignore[arg-type]
    with pytest.raises(KinematicsInputError):
        model.com(bad)  # type: ignore[arg-type]


def test_bad_other_inputs(model: ArmModel) -> None:
    with pytest.raises(KinematicsInputError):
        model.shape_from_motors(np.zeros(5))
    with pytest.raises(KinematicsInputError):
        model.shape_from_motors(np.array([np.nan] * 6))
    with pytest.raises(KinematicsInputError):
        model.tip_pose(np.zeros((3, 2)), frame="I")
    with pytest.raises(KinematicsInputError):
        model.shape_from_tendon_lengths(np.zeros((3, 3)))
    with pytest.raises(KinematicsInputError):
        model.com_moment(np.zeros((3, 2)), np.ones((3, 3)))


def test_yaml_typo_is_reported_with_file_and_line(tmp_path: Path) -> None:
    text = (ROOT / "configs" / "vehicle.yaml").read_text().replace("base_offset_mm: 140.0", "base_offset_m: 0.14")
    path = tmp_path / "vehicle.yaml"
    path.write_text(text)
    line = next(i for i, s in enumerate(text.splitlines(), start=1) if "base_offset_m:" in s)
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    issue = exc.value.issues[0]
    assert issue.path == "vehicle.arm.base_offset_m" and issue.line == line and "unknown key" in issue.message
