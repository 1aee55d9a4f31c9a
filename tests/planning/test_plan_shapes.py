"""UAV test trajectories: derivatives consistent up to jerk, geometry, rest at start/end, set-points."""

from __future__ import annotations

import numpy as np
import pytest

from aet_rt.control.uav import UavReference
from aet_rt.planning.errors import PlanningInputError
from aet_rt.planning.shapes import PathOptions, PathSample, circle, figure_eight, heart, rectangle

PATHS = {
    "circle": lambda: circle(1.5, 12.0, PathOptions(centre=(1.0, -2.0), altitude_m=1.2, ramp_s=3.0, laps=2)),
    "heart": lambda: heart(1.0, 15.0, PathOptions(ramp_s=4.0, laps=1)),
    "figure_eight": lambda: figure_eight(2.0, 14.0, PathOptions(yaw_rad=0.4, ramp_s=3.0, laps=1)),
    "rectangle_flow": lambda: rectangle(2.0, 1.0, 12.0, laps=2),
    "rectangle_stop": lambda: rectangle(2.0, 1.0, 12.0, stop_at_corners=True),
}


def _fd_errors(s: PathSample, h: float) -> list[float]:
    pairs = ((s.position, s.velocity), (s.velocity, s.acceleration), (s.acceleration, s.jerk))
    return [float(np.abs(np.gradient(x, h, axis=0)[1:-1] - y[1:-1]).max() / np.abs(y).max()) for x, y in pairs]


@pytest.mark.parametrize("name", list(PATHS))
def test_derivatives_up_to_jerk_are_consistent(name: str) -> None:
    path = PATHS[name]()
    assert path.duration is not None
    t = np.linspace(0.0, path.duration, 40001)
    errors = _fd_errors(path.sample(t), t[1] - t[0])
    limit = [1e-5, 1e-4, 1e-2] if name != "rectangle_stop" else [1e-5, 1e-3, np.inf]  # jerk jumps at stops
    assert all(e < lim for e, lim in zip(errors, limit, strict=True)), errors


@pytest.mark.parametrize("name", list(PATHS))
def test_starts_and_ends_at_rest_on_the_same_point(name: str) -> None:
    path = PATHS[name]()
    assert path.duration is not None
    s = path.sample(np.array([0.0, path.duration, path.duration + 5.0, -1.0]))
    np.testing.assert_allclose(s.position[1:], np.broadcast_to(s.position[0], (3, 3)), atol=1e-9)
    np.testing.assert_allclose(s.velocity, 0.0, atol=1e-9)
    np.testing.assert_allclose(s.acceleration, 0.0, atol=1e-9)


def test_circle_geometry_and_speed() -> None:
    path = circle(1.5, 12.0, PathOptions(centre=(1.0, -2.0), altitude_m=1.2, ramp_s=3.0, laps=2))
    t = np.linspace(3.0, 24.0, 500)  # the cruise part
    s = path.sample(t)
    np.testing.assert_allclose(np.hypot(s.position[:, 0] - 1.0, s.position[:, 1] + 2.0), 1.5, atol=1e-12)
    np.testing.assert_allclose(s.position[:, 2], 1.2)
    np.testing.assert_allclose(np.linalg.norm(s.velocity, axis=1), 1.5 * 2 * np.pi / 12.0, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s.acceleration, axis=1), 1.5 * (2 * np.pi / 12.0) ** 2, rtol=1e-12)


def test_endless_circle_is_periodic() -> None:
    path = circle(1.0, 8.0)
    assert path.duration is None
    a, b = path.sample(np.array([1.3, -3.0])), path.sample(np.array([9.3, 5.0]))
    np.testing.assert_allclose(a.position, b.position, atol=1e-12)
    np.testing.assert_allclose(a.jerk, b.jerk, atol=1e-12)


def test_heart_and_figure_eight_shapes() -> None:
    u = np.linspace(0, 2 * np.pi, 2001)
    h = heart(1.0, 10.0)
    s = h.sample(u / (2 * np.pi) * 10.0)
    np.testing.assert_allclose(s.position[:, 0], np.sin(u) ** 3, atol=1e-12)  # 16 sin³u / 16
    y = (13 * np.cos(u) - 5 * np.cos(2 * u) - 2 * np.cos(3 * u) - np.cos(4 * u)) / 16
    np.testing.assert_allclose(s.position[:, 1], y, atol=1e-12)
    f = figure_eight(2.0, 10.0).sample(u / (2 * np.pi) * 10.0)
    np.testing.assert_allclose(f.position[:, 1], f.position[:, 0] * np.cos(u), atol=1e-12)
    assert np.abs(f.position[:, 0]).max() == pytest.approx(2.0)


def test_rectangle_passes_the_corners() -> None:
    for stop in (False, True):
        path = rectangle(2.0, 1.0, 12.0, laps=1, stop_at_corners=stop, centre=(0.5, 0.5), altitude_m=2.0)
        b = path.trajectory.breaks
        np.testing.assert_allclose(path.sample(b).position[:, :2],
                                   [[-0.5, 0], [1.5, 0], [1.5, 1], [-0.5, 1], [-0.5, 0]], atol=1e-10)
        np.testing.assert_allclose(b[-1], 12.0)
        corner_speed = np.linalg.norm(path.sample(b[1:-1]).velocity, axis=1)
        assert np.all(corner_speed < 1e-9) if stop else np.all(corner_speed > 0.1)


def test_setpoint_is_controller_compatible() -> None:
    sp = figure_eight(2.0, 14.0, PathOptions(yaw_rad=0.4)).setpoint(2.0)
    assert isinstance(sp, UavReference)
    assert sp.position_m.shape == sp.velocity_m_s.shape == sp.acceleration_m_s2.shape == (3,)
    assert sp.yaw_rad == 0.4


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(PlanningInputError, match="radius"):
        circle(-1.0, 5.0)
    with pytest.raises(PlanningInputError, match="period"):
        heart(1.0, 0.0)
    with pytest.raises(PlanningInputError, match="laps"):
        rectangle(1.0, 1.0, 5.0, laps=0)
    with pytest.raises(PlanningInputError, match="ramp_s"):
        circle(1.0, 5.0, PathOptions(ramp_s=6.0, laps=1))


def test_controller_on_a_perfectly_tracked_path_commands_the_flatness_attitude() -> None:
    """Fed its own set-point as the state, the UAV position controller asks for the attitude flatness predicts."""
    from aet_rt.control.uav import HoverThrustEstimator, UavGains, UavPositionController
    from aet_rt.planning.rotation import flat_attitude

    path = heart(1.0, 10.0, PathOptions(yaw_rad=0.6, ramp_s=2.0, laps=1))
    ctrl = UavPositionController(UavGains(), HoverThrustEstimator())
    for t in (1.0, 3.3, 6.1, 9.0):
        sp = path.setpoint(t)
        out = ctrl.update(sp.position_m, sp.velocity_m_s, np.eye(3), sp, 0.01)
        assert not out.tilt_limited
        q = out.quaternion_wxyz
        R_flat = flat_attitude(sp.acceleration_m_s2, sp.yaw_rad)
        w, x, y, z = q
        R_cmd = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
        np.testing.assert_allclose(R_cmd, R_flat, atol=1e-9)
