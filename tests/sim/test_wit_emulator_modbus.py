"""WitMotion RS485 (Modbus-RTU) emulator, polled by our ModbusParser: reads, writes, exceptions, latency, two
addresses on one bus."""

from __future__ import annotations

import asyncio
import struct
from pathlib import Path

import numpy as np
import pytest

from aet_rt.config import load_config
from aet_rt.runtime import run_virtual
from aet_rt.sim.imu.device import ImuNoise, WitDevice
from aet_rt.sim.imu.emulator import WitModbusEmulator
from aet_rt.sim.world import World
from aet_rt.transport import MemoryLink
from protocols.witmotion import (
    ExceptionResponse,
    ModbusFrame,
    ModbusParser,
    ReadRequest,
    ReadResponse,
    WriteRequest,
    WriteResponse,
)
from protocols.witmotion.modbus import with_crc

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"
BAUD = 115200
BYTE_S = 10 / BAUD


async def _poll(
    link: MemoryLink, request: ReadRequest | WriteRequest, listen_s: float = 0.02, raw: bytes | None = None
) -> list[tuple[float, ModbusFrame]]:
    loop = asyncio.get_running_loop()
    parser = ModbusParser("bus")
    parser.expect(request)
    t0 = loop.time()
    link.host.write(raw if raw is not None else request.encode())
    out: list[tuple[float, ModbusFrame]] = []
    while True:
        try:
            data = await asyncio.wait_for(link.host.read(), max(0.0, t0 + listen_s - loop.time()))
        except TimeoutError:
            return out
        out += [(loop.time() - t0, f) for f in parser.feed(data)]


def _rig(world: World, addresses: tuple[int, ...]) -> tuple[MemoryLink, list[WitDevice], WitModbusEmulator]:
    link = MemoryLink("wit485", BAUD, half_duplex=True)
    devices = []
    for k, address in enumerate(addresses):
        d = WitDevice(world.rng(f"imu{k + 1}"), ImuNoise.none())
        d.configure(0x1E, 0x0D, 0x06, address)
        devices.append(d)
    emulator = WitModbusEmulator(link.device, [(d, k + 1) for k, d in enumerate(devices)], world, response_s=0.002)
    return link, devices, emulator


def test_modbus_reads_writes_exceptions_and_latency() -> None:
    world = World(load_config(CONFIG), physics_hz=1000.0)
    world.start_hovering(5.0)

    async def main() -> None:
        link, (imu1, imu2), emulator = _rig(world, (0x50, 0x51))
        await link.open()
        task = asyncio.create_task(emulator.serve())
        try:
            request = ReadRequest(0x50, 0x34, 12)
            ((t, reply),) = await _poll(link, request, raw=bytes.fromhex("50 03 00 34 00 0C 09 80"))  # PROTOCOLS §2
            assert isinstance(reply, ReadResponse) and reply.address == 0x50 and reply.start == 0x34
            values = reply.decoded()
            assert (values["acc_x_g"], values["acc_y_g"], values["acc_z_g"]) == pytest.approx((0, 0, 1), abs=1e-3)
            assert (values["roll_deg"], values["pitch_deg"]) == pytest.approx((0.0, 0.0), abs=0.01)  # hanging: level
            # request on the wire, the unit's latency, then the reply's own wire time
            assert t == pytest.approx(8 * BYTE_S + 0.002 + request.response_size * BYTE_S, abs=1e-9)
            ((_, q),) = await _poll(link, ReadRequest(0x51, 0x51, 4))
            assert isinstance(q, ReadResponse) and q.address == 0x51
            assert np.linalg.norm(np.array(q.values) / 32768.0) == pytest.approx(1.0, abs=1e-3)
            bad = ReadRequest(0x50, 0x8F, 2)  # runs past the register file: our encoder refuses to build it
            ((_, exc),) = await _poll(link, bad, raw=with_crc(struct.pack(">BBHH", 0x50, 0x03, 0x8F, 2)))
            assert exc == ExceptionResponse(0x50, 0x03, 0x02)
            assert await _poll(link, ReadRequest(0x52, 0x34, 3)) == []  # nobody at 0x52
            # writes: answered by their echo; they act only after the unlock
            ((_, echo),) = await _poll(link, WriteRequest(0x51, 0x1A, 0x52))
            assert echo == WriteResponse(0x51, 0x1A, 0x52) and imu2.address == 0x51
            await _poll(link, WriteRequest(0x51, 0x69, 0xB588))
            await _poll(link, WriteRequest(0x51, 0x1A, 0x52))
            assert imu2.address == 0x52
            # the reference unlock and set-address-0x51 frames, sent to the unit at 0x50
            await _poll(link, WriteRequest(0x50, 0x69, 0xB588), raw=bytes.fromhex("50 06 00 69 B5 88 22 A1"))
            set_address = bytes.fromhex("50 06 00 1A 00 51 64 70")
            ((_, echo),) = await _poll(link, WriteRequest(0x50, 0x1A, 0x51), raw=set_address)
            assert echo == WriteResponse(0x50, 0x1A, 0x51) and imu1.address == 0x51
            ((_, moved),) = await _poll(link, ReadRequest(0x52, 0x3D, 3))
            assert isinstance(moved, ReadResponse) and moved.address == 0x52
            assert emulator.counters.modbus_exceptions == 1
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            await link.close()

    run_virtual(main())
