"""The STS and WitMotion emulators served on real ptys (HIL): the emulator echoes and paces its own bytes.

Real time and real file descriptors: generous timeouts, no timing asserts.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

from aet_rt.config import AetConfig, load_config
from aet_rt.sim.backend import make_imu, make_servos, serve_hil, serve_on_pty, sts_on_pty, wit_on_pty
from aet_rt.sim.world import World
from aet_rt.transport import PtyLink
from protocols.sts import BusParser, ping, write_register
from protocols.witmotion import WitParser

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"
HIL_CONFIG = CONFIG.with_name("hil.yaml")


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


def test_serve_hil_puts_the_devices_on_the_configured_paths(tmp_path: Path) -> None:
    data = load_config(HIL_CONFIG).model_dump(mode="json")
    serve = data["hil"]["serve"]
    serve["servo_bus"] = f"pty:{tmp_path}/servo_bus"
    serve["imus"] = {str(d): f"pty:{tmp_path}/imu{d}" for d in (1, 2, 3)}
    data["devices"]["servo_bus"]["link"] = serve["servo_bus"]  # the runtime opens what aet-hil serves
    for imu in data["devices"]["imus"]:
        imu["link"] = serve["imus"][str(imu["disk"])]
    data["hil"]["faults"]["unplugged_imus"] = [3]
    cfg = AetConfig.model_validate(data)
    world = World(cfg)

    async def main() -> None:
        hil = await serve_hil(cfg, world, run_physics=False)
        try:
            assert (tmp_path / "servo_bus").resolve() == Path(hil.services["servo_bus"].slave_path)
            bus = PtyLink(str(tmp_path / "servo_bus"), 1_000_000)
            imu1 = PtyLink(str(tmp_path / "imu1"), 230400)
            await bus.open()
            await imu1.open()
            parser = BusParser()
            parser.expect_echo(ping(4))
            bus.write(ping(4))
            (reply,) = await _read_until(bus, parser, 1)
            assert reply.servo_id == 4  # type: ignore[attr-defined]
            assert len(await _read_until(imu1, WitParser(), 8)) >= 8
            assert hil.imus[3].faults.unplugged
            await bus.close()
            await imu1.close()
        finally:
            await hil.stop()
        assert not (tmp_path / "servo_bus").exists()

    asyncio.run(main())
