"""The runtime's own drivers (ServoBus, ImuArray) against the simulation built from configs/sim.yaml: real bytes
through memory links on virtual time, physics running."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest

from aet_rt.config import AetConfig, load_config
from aet_rt.devices.imu_array import ImuArray
from aet_rt.devices.servo_bus import ServoBus
from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.sim.backend import build_sim
from aet_rt.sim.servo_bus.motor import MotorMode
from aet_rt.sim.world import World
from aet_rt.state import DeviceState, StateStore
from aet_rt.transport import open_link

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"


@pytest.fixture(scope="module")
def cfg() -> AetConfig:
    return load_config(CONFIG)


def test_servo_bus_driver_configures_and_cycles_on_the_emulated_bus(cfg: AetConfig) -> None:
    assert cfg.devices is not None
    bus_cfg = cfg.devices.servo_bus
    speeds = np.array([1.0, -1.0, 0.5, 0.0, 0.3, -0.3])  # rad/s of each reel shaft, motor order

    async def main() -> None:
        world = World(cfg, physics_hz=1000.0)
        world.start_hovering(3.0)
        sim = await build_sim(cfg, world)
        link = await open_link(bus_cfg.transport_link)
        store = StateStore(n_servos=len(bus_cfg.servos))
        bus = ServoBus(bus_cfg, link, VirtualClock.current(), store.claim("servo_bus", ServoBus.fields(bus_cfg)))
        try:
            setup = await bus.configure()
            assert [s.state for s in setup] == [DeviceState.OK] * 6
            assert [s.model for s in setup] == [521] * 6
            task = asyncio.create_task(bus.run())
            for _ in range(250):
                bus.submit_cycle(speeds)
                await asyncio.sleep(0.002)
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            d = store.snapshot().motor_displacement.value
            np.testing.assert_allclose(d.d_m, world.reel_displacements_m(), atol=1e-4)  # within a cycle's travel
            np.testing.assert_allclose(d.rate_m_s, speeds * world.reel_radius_m, rtol=0.02, atol=1e-5)
            health = bus.health()
            assert health.state is DeviceState.OK and health.counters["checksum_errors"] == 0
            assert sim.bus.counters.replies >= 6 * 250
        finally:
            await link.close()
            await sim.stop()

    run_virtual(main())


def test_imu_array_driver_reads_the_emulated_end_disks(cfg: AetConfig) -> None:
    assert cfg.devices is not None
    imus = cfg.devices.imus

    async def main() -> None:
        world = World(cfg, physics_hz=1000.0)
        world.bench = True  # the airframe on a stand: the disks move only with the arm
        sim = await build_sim(cfg, world)
        for servo_id, steps in ((1, 900), (4, -600)):
            m = world.motors[servo_id]
            m.regs.mode, m.regs.goal_position, m.regs.goal_speed, m.regs.torque_enable = (
                MotorMode.POSITION, 2048 + steps, 3000, 1
            )
        links = [await open_link(i.transport_link) for i in imus]
        store = StateStore(n_servos=6)
        array = ImuArray(imus, links, VirtualClock.current(), store.claim("imu", ImuArray.fields(imus)))
        task = asyncio.create_task(array.run())
        try:
            await asyncio.sleep(2.0)  # the arm settles
            snap = store.snapshot()
            truth = world.model.end_disk_attitudes(world.shape, world.R_IB)
            for k in range(3):
                att = snap.end_disks[k].value
                assert not att.stale
                measured = np.degrees([att.pitch_rad, att.roll_rad])
                assert measured == pytest.approx(truth[k], abs=1.0)  # noise, bias and quantisation of the unit
            assert np.abs(truth).max() > 5.0
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            for link in links:
                await link.close()
            await sim.stop()

    run_virtual(main())
