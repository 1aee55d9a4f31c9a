"""The World: hover equilibrium, the arm's COM tilting the UAV (sign), map consistency, end-disk truth, determinism."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest

from aet_rt.config import AetConfig, load_config
from aet_rt.kinematics.model import ArmModel
from aet_rt.runtime import run_virtual
from aet_rt.sim.servo_bus.motor import MotorMode
from aet_rt.sim.world import World, arm_frames, run_world
from tests.golden.seeded import assert_stored

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"


@pytest.fixture(scope="module")
def cfg() -> AetConfig:
    return load_config(CONFIG)


def _world(cfg: AetConfig, **kw: float) -> World:
    return World(cfg, physics_hz=1000.0, **kw)  # type: ignore[arg-type]


def _drive(world: World, servo_id: int, steps: int) -> None:
    """Position-mode goal ``steps`` away from 2048 for one reel servo."""
    m = world.motors[servo_id]
    m.regs.mode, m.regs.goal_position, m.regs.goal_speed = MotorMode.POSITION, 2048 + steps, 2000


def test_hover_equilibrium_with_the_arm_hanging_straight(cfg: AetConfig) -> None:
    world = _world(cfg)
    world.start_hovering(2.0)
    assert world.hover_command == pytest.approx(cfg.vehicle.uav.hover_throttle, rel=1e-9)
    world.advance(2.0)
    s = world.quad.state
    assert np.abs(s.position_m - [0.0, 0.0, 2.0]).max() < 1e-6
    assert np.abs(s.attitude - np.eye(3)).max() < 1e-9
    truth = world.end_disks
    assert truth.specific_force_m_s2 == pytest.approx(np.tile([0.0, 0.0, 9.80665], (3, 1)), abs=1e-6)
    assert np.abs(truth.rate_rad_s).max() < 1e-9


def test_bending_moves_the_com_and_tilts_the_uav_towards_it(cfg: AetConfig) -> None:
    world = _world(cfg)
    world.start_hovering(5.0)
    com0 = world.arm_load.com_m.copy()
    _drive(world, 1, 1200)  # section 1, axis r
    world.advance(0.15)
    shift = world.arm_load.com_m - com0
    horizontal = np.array([shift[0], shift[1], 0.0])
    assert np.linalg.norm(horizontal) > 0.005  # the COM moved sideways in the body frame
    # Pushing the COM sideways (reaction) and its weight there both sink that side of the airframe.
    direction = horizontal / np.linalg.norm(horizontal)
    assert (world.quad.state.attitude @ direction)[2] < -1e-3
    tilt = np.degrees(np.arccos(world.quad.state.attitude[2, 2]))
    assert 0.05 < tilt < 10.0  # slight: no controller, 0.15 s
    # the body turns about the axis of the gravity moment the model predicts for this shape, level
    moment = world.model.com_moment(world.shape)
    assert float(moment[:2] @ world.quad.state.rates_rad_s[:2]) > 0.0
    # (later the arm hanging 0.47 m below swings back under the centre: a pendulum, not a monotonic tilt)


def test_settled_shape_is_what_the_calibrated_map_reads_from_the_motors(cfg: AetConfig) -> None:
    world = _world(cfg)
    world.start_hovering(5.0)
    for servo_id, steps in ((1, 600), (2, -400), (3, 300), (6, 500)):
        _drive(world, servo_id, steps)
    for _ in range(3):  # keep the airframe level so only the arm's own dynamics act
        world.advance(0.5)
        world.quad.state.attitude = np.eye(3)
        world.quad.state.rates_rad_s = np.zeros(3)
    D_mm = world.reel_displacements_m() * 1e3
    read_back = ArmModel.from_config(cfg).shape_from_motors(D_mm).w
    # equal up to the backlash play (0.3 mm) and the small gravity sag
    assert np.abs(world.shape.w - read_back).max() < np.radians(2.0)
    assert np.abs(read_back).max() > np.radians(10.0)


def test_end_disk_attitude_agrees_with_the_kinematics(cfg: AetConfig) -> None:
    world = _world(cfg)
    world.start_hovering(5.0)
    _drive(world, 1, 900)
    _drive(world, 4, -700)
    world.advance(0.6)
    R = world.end_disks.rotation
    pitch = np.degrees(np.arcsin(-R[:, 2, 0]))
    roll = np.degrees(np.arctan2(R[:, 2, 1], R[:, 2, 2]))
    expected = world.model.end_disk_attitudes(world.shape, world.R_IB)
    assert np.column_stack([pitch, roll]) == pytest.approx(expected, abs=1e-6)
    assert np.abs(world.end_disks.rate_rad_s).max() > 1e-3  # still moving: the rates are not all zero


def test_same_seed_same_trajectory_other_seed_differs(cfg: AetConfig) -> None:
    def trajectory(seed: int) -> np.ndarray:
        world = World(cfg, seed=seed, physics_hz=500.0)
        world.wind.gust_std_m_s = 1.0
        world.start_hovering(5.0)
        _drive(world, 2, 800)
        out = []
        for _ in range(20):
            world.advance(0.05)
            out.append(np.concatenate([world.quad.state.position_m, world.end_disks.rate_rad_s.ravel()]))
        return np.array(out)

    a, b, c = trajectory(3), trajectory(3), trajectory(4)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    assert_stored("sim.world.trajectory.seed3", a)


def test_run_world_keeps_world_time_with_the_loop(cfg: AetConfig) -> None:
    world = _world(cfg)

    async def main() -> float:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        task = asyncio.create_task(run_world(world, rate_hz=250.0))
        await asyncio.sleep(0.2005)  # just past the 50th wake-up (timers at equal times run in creation order)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        return loop.time() - t0

    elapsed = run_virtual(main())
    assert world.steps == int(elapsed / world.dt) == 200
    assert world.skipped_steps == 0


def test_run_world_raises_what_a_step_raised_and_stops_stepping(cfg: AetConfig) -> None:
    world = _world(cfg)
    step = world.step

    def failing() -> None:
        if world.steps == 30:
            raise FloatingPointError("diverged")
        step()

    world.step = failing  # type: ignore[method-assign]

    async def main() -> None:
        task = asyncio.create_task(run_world(world))
        await asyncio.sleep(0.1)
        assert task.done()
        with pytest.raises(FloatingPointError, match="diverged"):
            await task

    run_virtual(main())
    assert world.steps == 30  # no step after the failure: the timer chain ended


def test_scalar_arm_frames_match_the_arm_model(cfg: AetConfig) -> None:
    model = ArmModel.from_config(cfg)
    rng = np.random.default_rng(5)
    for w in [np.zeros((3, 2)), np.full((3, 2), 1e-5), *rng.normal(0.0, 0.9, (20, 3, 2))]:
        R, p, com = arm_frames(w, model.geometry)
        T = model.disk_poses(w)
        assert np.allclose(R, T[:, :3, :3], atol=1e-12) and np.allclose(p, T[:, :3, 3], atol=1e-12)
        assert np.allclose(com, model.com(w), atol=1e-12)


def test_bench_holds_the_airframe_while_the_arm_moves(cfg: AetConfig) -> None:
    world = _world(cfg)
    world.bench = True
    world.quad.state.position_m = np.array([0.0, 0.0, 1.0])
    _drive(world, 3, 900)
    world.advance(0.5)
    assert np.array_equal(world.quad.state.attitude, np.eye(3))
    assert np.array_equal(world.quad.state.position_m, [0.0, 0.0, 1.0])
    assert np.abs(world.shape.w[1]).max() > np.radians(5.0)  # section 2 bent
