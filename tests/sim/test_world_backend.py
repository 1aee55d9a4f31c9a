"""build_sim: the config's memory: links come alive, the runtime's open_link reaches the emulators, faults apply."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from aet_rt.config import AetConfig, load_config
from aet_rt.config.model import AetConfig as _Cfg
from aet_rt.runtime import run_virtual
from aet_rt.sim.backend import build_sim
from aet_rt.sim.world import World
from aet_rt.transport import MemoryLink, open_link
from protocols.sts import BusParser, ServoError, ping, sync_read
from protocols.witmotion import WitParser
from tests.golden.seeded import assert_stored

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"


@pytest.fixture(scope="module")
def cfg() -> AetConfig:
    return load_config(CONFIG)


def _with_faults(cfg: AetConfig, **faults: object) -> AetConfig:
    data = cfg.model_dump(mode="json")
    data["sim"]["faults"].update(faults)
    return _Cfg.model_validate(data)


async def _read_for(link: object, seconds: float) -> bytes:
    loop = asyncio.get_running_loop()
    end = loop.time() + seconds
    out = b""
    while True:
        try:
            out += await asyncio.wait_for(link.read(), max(0.0, end - loop.time()))  # type: ignore[attr-defined]
        except TimeoutError:
            return out


def test_runtime_links_reach_the_emulators(cfg: AetConfig) -> None:
    async def main() -> None:
        world = World(cfg, physics_hz=1000.0)
        world.start_hovering(3.0)
        sim = await build_sim(cfg, world)
        try:
            bus = await open_link(cfg.devices.servo_bus.transport_link)
            imu = await open_link(cfg.devices.imus[1].transport_link)
            parser = BusParser()
            request = sync_read(56, 8, [s.id for s in cfg.devices.servo_bus.servos])
            parser.expect_echo(request)  # the one-wire bus echoes the host's bytes
            bus.write(request)
            replies = parser.feed(await _read_for(bus, 0.01))
            assert [p.servo_id for p in replies] == [1, 2, 3, 4, 5, 6] and parser.counters.echoes == 1
            parser_imu = WitParser()
            parser_imu.feed(await _read_for(imu, 0.001))  # what arrived before
            frames = parser_imu.feed(await _read_for(imu, 0.1))
            assert 76 <= len(frames) <= 84  # 4 frames at 200 Hz for 0.1 s
            assert world.time_s == pytest.approx(asyncio.get_running_loop().time(), abs=2e-3)
            await bus.close()
            await imu.close()
        finally:
            await sim.stop()
        assert MemoryLink.lookup("servo_bus") is not None and not sim.links["servo_bus"].host.is_open

    run_virtual(main())


def test_config_faults_are_applied(cfg: AetConfig) -> None:
    faulty = _with_faults(
        cfg,
        unplugged_imus=[2],
        overloaded_servos=[3],
        link_outages=[{"device": "servo_bus", "at_s": 0.05, "duration_s": 0.1}],
    )

    async def main() -> None:
        world = World(faulty, physics_hz=500.0)
        sim = await build_sim(faulty, world, echo=False)
        try:
            bus = await open_link(faulty.devices.servo_bus.transport_link)
            imu2 = await open_link(faulty.devices.imus[1].transport_link)
            bus.write(ping(3))
            (status,) = BusParser().feed(await _read_for(bus, 0.01))
            assert status.error & ServoError.OVERLOAD
            assert await _read_for(imu2, 0.05) == b""
            await asyncio.sleep(0.05)  # inside the outage
            bus.write(ping(1))
            assert await _read_for(bus, 0.01) == b""
            await asyncio.sleep(0.1)
            bus.write(ping(1))
            assert len(BusParser().feed(await _read_for(bus, 0.01))) == 1
            await bus.close()
            await imu2.close()
        finally:
            await sim.stop()

    run_virtual(main())


def test_whole_sim_is_deterministic_per_seed(cfg: AetConfig) -> None:
    async def capture(seed: int) -> tuple[bytes, bytes]:
        world = World(cfg, seed=seed, physics_hz=1000.0)
        world.wind.gust_std_m_s = 0.5
        world.start_hovering(3.0)
        sim = await build_sim(cfg, world)  # IMU noise and bias on (defaults)
        try:
            bus = await open_link(cfg.devices.servo_bus.transport_link)  # type: ignore[union-attr]
            imu = await open_link(cfg.devices.imus[2].transport_link)  # type: ignore[union-attr]
            sim.servo(5).faults.drop_reply_probability = 0.3
            servo_bytes = b""
            for _ in range(20):
                bus.write(sync_read(56, 8, [1, 2, 3, 4, 5, 6]))
                servo_bytes += await _read_for(bus, 0.002)
            imu_bytes = await _read_for(imu, 0.1)
            await bus.close()
            await imu.close()
            return servo_bytes, imu_bytes
        finally:
            await sim.stop()

    a, b, c = (run_virtual(capture(s)) for s in (11, 11, 12))
    assert a == b
    assert a[1] != c[1] and a[0] != c[0]
    assert_stored("sim.backend.servo_and_imu_bytes.seed11", a)
    assert_stored("sim.backend.servo_and_imu_bytes.seed12", c)
