"""The STS and WitMotion emulators served on real ptys (HIL): the emulator echoes and paces its own bytes.

Real time and real file descriptors: generous timeouts, no timing asserts.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

from aet_rt.config import load_config
from aet_rt.sim.backend import make_imu, make_servos, serve_on_pty, sts_on_pty, wit_on_pty
from aet_rt.sim.world import World
from aet_rt.transport import PtyLink
from protocols.sts import BusParser, ping, write_register
from protocols.witmotion import WitParser

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"


async def _read_until(link: PtyLink, parser: BusParser | WitParser, count: int, timeout: float = 5.0) -> list[object]:
    out: list[object] = []
    async with asyncio.timeout(timeout):
        while len(out) < count:
            out += parser.feed(await link.read())
    return out


def test_servo_bus_on_a_pty_echoes_and_answers(tmp_path: Path) -> None:
    cfg = load_config(CONFIG)
    world = World(cfg)
    servos = make_servos(cfg, world)

    async def main() -> None:
        service = await serve_on_pty(sts_on_pty(servos, echo=True), cfg.devices.servo_bus.baud)
        client = PtyLink(service.slave_path, cfg.devices.servo_bus.baud)
        try:
            await client.open()
            parser = BusParser()
            for servo_id in (1, 6):
                frame = ping(servo_id)
                parser.expect_echo(frame)
                client.write(frame)
                (reply,) = await _read_until(client, parser, 1)
                assert reply.servo_id == servo_id  # type: ignore[attr-defined]
            assert parser.counters.echoes == 2
            frame = write_register(2, "lock", 0)
            parser.expect_echo(frame)
            client.write(frame)
            await _read_until(client, parser, 1)
        finally:
            await client.close()
            await service.stop()
        bus = service.emulator
        paths = bus.save_eeprom(tmp_path)  # type: ignore[attr-defined]
        assert len(paths) == 6 and json.loads(paths[1].read_text())["registers"]["id"] == 2

    asyncio.run(main())


def test_imu_stream_on_a_pty() -> None:
    cfg = load_config(CONFIG)
    world = World(cfg)
    imu = cfg.devices.imus[0]
    device = make_imu(imu, world)

    async def main() -> None:
        service = await serve_on_pty(wit_on_pty(device, world, imu.disk), imu.baud)
        client = PtyLink(service.slave_path, imu.baud)
        try:
            await client.open()
            frames = await _read_until(client, WitParser(), 40)
            assert len(frames) >= 40
        finally:
            await client.close()
            await service.stop()

    asyncio.run(main())
