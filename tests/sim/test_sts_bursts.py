"""The sim's servo emulator hands a sync read's replies to the driver as one burst: the driver must see exactly what
one delivery per reply gives (stamps, values, staleness, counters), also with the emulator's reply faults on."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from aet_rt.config import AetConfig, load_config
from aet_rt.devices.servo_bus import ServoBus
from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.sim.backend import build_sim
from aet_rt.sim.world import World
from aet_rt.state import StateStore
from aet_rt.transport import BurstStream, open_link
from tests.devices.scripted import LinkWithout

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"


@pytest.fixture(scope="module")
def cfg() -> AetConfig:
    return load_config(CONFIG)


def _run(cfg: AetConfig, bursts: bool, faults: bool) -> list[Any]:
    assert cfg.devices is not None
    bus_cfg = cfg.devices.servo_bus
    speeds = np.array([1.0, -1.0, 0.5, 0.0, 0.3, -0.3])

    async def main() -> list[Any]:
        world = World(cfg, physics_hz=1000.0)
        world.start_hovering(3.0)
        sim = await build_sim(cfg, world)
        if faults:
            for servo, (drop, late, corrupt) in zip(
                sim.servos, [(0.1, 0.0, 0.0), (0.0, 0.15, 0.0), (0.0, 0.0, 0.1), (0.05, 0.05, 0.05)], strict=False
            ):
                servo.faults.drop_reply_probability = drop
                servo.faults.late_reply_probability = late
                servo.faults.late_reply_s = 0.0004
                servo.faults.corrupt_reply_probability = corrupt
        host = await open_link(bus_cfg.transport_link)
        link = host if bursts else LinkWithout(host, "listen_bursts", "next_arrival")
        assert isinstance(link, BurstStream) is bursts
        store = StateStore(n_servos=len(bus_cfg.servos))
        bus = ServoBus(bus_cfg, link, VirtualClock.current(), store.claim("servo_bus", ServoBus.fields(bus_cfg)))  # type: ignore[arg-type]
        out: list[Any] = []
        try:
            await bus.configure()
            task = asyncio.create_task(bus.run())
            for _ in range(200):
                bus.submit_cycle(speeds)
                await asyncio.sleep(0.002)
                snap = store.snapshot()
                out.append([(s.stamp, s.value.stale, s.value.position_rad) for s in snap.servos])
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            out.append([bus.servo_health(k).counters for k in range(6)])
            out.append(bus.health().counters)
        finally:
            await host.close()
            await sim.stop()
        return out

    return run_virtual(main())


@pytest.mark.parametrize("faults", [False, True])
def test_bursts_give_the_driver_what_one_delivery_per_reply_gives(cfg: AetConfig, faults: bool) -> None:
    one_by_one = _run(cfg, bursts=False, faults=faults)
    assert _run(cfg, bursts=True, faults=faults) == one_by_one
    counters = one_by_one[-1]
    if faults:
        assert {"missing", "corrupt"} <= set(counters), counters  # the faults did bite
    else:
        assert counters.get("missing", 0) == 0
