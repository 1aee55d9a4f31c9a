"""WitMotion emulator: the stream decoded by our WitParser and by the independent `witmotion` package, rates and
the baud limit, commands (unlock, rate, content, baud after save, calibration, READADDR), fault knobs."""

from __future__ import annotations

import asyncio
import random
from collections import Counter, defaultdict
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aet_rt.config import AetConfig, load_config
from aet_rt.runtime import run_virtual
from aet_rt.sim.imu.device import ImuNoise, WitDevice
from aet_rt.sim.imu.emulator import WitStreamEmulator
from aet_rt.sim.servo_bus.motor import MotorMode
from aet_rt.sim.world import World, run_world
from aet_rt.transport import MemoryLink
from protocols.witmotion import (
    AccelerationFrame,
    AngleFrame,
    AngularRateFrame,
    BaudRate,
    Calibration,
    FrameType,
    OutputRate,
    QuaternionFrame,
    RegisterValueFrame,
    WitFrame,
    WitParser,
    configure_sequence,
    content_mask,
    encode_baud,
    encode_calibration,
    encode_command,
    encode_content,
    encode_output_rate,
    encode_read_registers,
    encode_save,
    encode_unlock,
)
from tests.external import require_module

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"
STANDARD = (FrameType.ACCELERATION, FrameType.ANGULAR_RATE, FrameType.ANGLE, FrameType.QUATERNION)


@pytest.fixture(scope="module")
def cfg() -> AetConfig:
    return load_config(CONFIG)


@dataclass
class ImuRig:
    world: World
    device: WitDevice
    link: MemoryLink
    emulator: WitStreamEmulator

    async def listen(self, seconds: float) -> list[tuple[float, bytes]]:
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        got = []
        while True:
            try:
                data = await asyncio.wait_for(self.link.host.read(), max(0.0, end - loop.time()))
            except TimeoutError:
                return got
            got.append((loop.time(), data))

    async def frames(self, seconds: float) -> list[WitFrame]:
        parser = WitParser()
        return [f for _, d in await self.listen(seconds) for f in parser.feed(d)]

    async def send(self, *commands: bytes) -> None:
        for c in commands:
            self.link.host.write(c)
            await asyncio.sleep(0.01)


@asynccontextmanager
async def imu_rig(
    cfg: AetConfig,
    *,
    baud: int = 230400,
    rate: OutputRate = OutputRate.HZ_200,
    types: tuple[FrameType, ...] = STANDARD,
    noise: ImuNoise | None = None,
    link_baud: int | None = None,
    physics: bool = False,
    disk: int = 1,
) -> AsyncIterator[ImuRig]:
    world = World(cfg, physics_hz=1000.0)
    world.start_hovering(5.0)
    device = WitDevice(world.rng(f"imu{disk}"), noise or ImuNoise.none())
    device.configure(content_mask(types), rate, BaudRate[f"B{baud}"], 0x50)
    link = MemoryLink("wit_test", link_baud or baud)
    await link.open()
    emulator = WitStreamEmulator(link.device, device, world, disk)
    tasks = [asyncio.create_task(emulator.serve())]
    if physics:
        tasks.append(asyncio.create_task(run_world(world)))
    try:
        yield ImuRig(world, device, link, emulator)
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await link.close()


def _bend(world: World) -> None:
    for servo_id, steps in ((1, 900), (2, -500)):
        m = world.motors[servo_id]
        m.regs.mode, m.regs.goal_position, m.regs.goal_speed = MotorMode.POSITION, 2048 + steps, 3000


def test_stream_values_follow_the_world_truth(cfg: AetConfig) -> None:
    async def main() -> None:
        async with imu_rig(cfg, physics=True) as rig:
            _bend(rig.world)
            await rig.listen(0.3)  # let the arm move
            parser = WitParser()
            latest: dict[type, WitFrame] = {}
            chunks = await rig.listen(0.02)
            for _, data in chunks:
                for f in parser.feed(data):
                    latest[type(f)] = f
            truth = rig.world.end_disks
            R = truth.rotation[0]
            roll, pitch, _yaw = latest[AngleFrame].angles_deg  # type: ignore[union-attr]
            assert roll == pytest.approx(np.degrees(np.arctan2(R[2, 1], R[2, 2])), abs=0.5)
            assert pitch == pytest.approx(np.degrees(np.arcsin(-R[2, 0])), abs=0.5)
            assert abs(roll) + abs(pitch) > 5.0  # the disk really is tilted
            q = np.array(latest[QuaternionFrame].quaternion)  # type: ignore[union-attr]
            R_q = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
            assert np.abs(R_q - R).max() < 0.02  # w, x, y, z order and the same rotation as the angle frame
            acc = np.array(latest[AccelerationFrame].acceleration_mps2)  # type: ignore[union-attr]
            assert np.abs(acc - truth.specific_force_m_s2[0]).max() < 0.5  # sampled up to 5 ms before the truth
            assert acc @ R[2, :] > 8.0  # mostly the ground reaction to gravity: up the world z, in the IMU frame
            gyro = np.array(latest[AngularRateFrame].rate_rads)  # type: ignore[union-attr]
            assert np.abs(gyro - truth.rate_rad_s[0]).max() < 0.3

    run_virtual(main())


def test_stream_rate_timestamps_and_independent_reader(cfg: AetConfig) -> None:
    witmotion = require_module("witmotion")

    async def main() -> list[tuple[float, bytes]]:
        async with imu_rig(cfg) as rig:
            return await rig.listen(0.5)

    chunks = run_virtual(main())
    times = np.array([t for t, _ in chunks])
    period = np.diff(times)
    assert period == pytest.approx(np.full(len(period), 0.005), abs=1e-9)  # 200 Hz on the loop clock
    data = b"".join(d for _, d in chunks)
    ours = WitParser().feed(data)
    assert Counter(type(f) for f in ours) == {
        AccelerationFrame: 100, AngularRateFrame: 100, AngleFrame: 100, QuaternionFrame: 100
    }
    theirs = _reference_messages(witmotion, data)
    assert len(theirs) == len(ours)
    for mine, ref in zip(ours, theirs, strict=True):
        if isinstance(mine, AngleFrame):
            assert (ref.roll, ref.pitch, ref.yaw) == pytest.approx(mine.angles_deg, abs=1e-9)
        elif isinstance(mine, QuaternionFrame):
            assert tuple(ref.q) == pytest.approx(mine.quaternion, abs=1e-9)
        elif isinstance(mine, AngularRateFrame):
            assert tuple(ref.w) == pytest.approx(mine.rate_dps, abs=1e-9)
        elif isinstance(mine, AccelerationFrame):
            assert tuple(a / witmotion.protocol.G for a in ref.a) == pytest.approx(mine.acceleration_g, abs=1e-9)
            assert ref.temp_celsius == mine.temperature_c


def _reference_messages(witmotion: object, data: bytes) -> list[object]:
    """Drive the `witmotion` package's own receive loop from a fake serial port (as tests/protocols do)."""

    class FakeSerial:
        def __init__(self, imu: object) -> None:
            self.imu, self.pos = imu, 0

        def read(self, size: int = 1) -> bytes:
            chunk = data[self.pos : self.pos + size]
            self.pos += len(chunk)
            if not chunk:
                self.imu.should_exit = True  # type: ignore[attr-defined]
            return chunk

    imu = object.__new__(witmotion.IMU)  # type: ignore[attr-defined]
    imu.should_exit = False
    imu.ser = FakeSerial(imu)
    got: list[object] = []
    imu.subscribers = defaultdict(list, {None: [got.append]})
    imu._rxloop()
    return got


def test_content_beyond_the_baud_is_not_sent(cfg: AetConfig) -> None:
    async def main() -> list[WitFrame]:
        async with imu_rig(cfg, baud=9600) as rig:
            return await rig.frames(1.0)

    frames = run_virtual(main())
    # 9600 baud carries 87 frames/s (11 B each), not 4 × 200: the unit falls behind and sends what fits
    assert 80 <= len(frames) <= 88
    assert rig_counts_ok(frames)


def rig_counts_ok(frames: list[WitFrame]) -> bool:
    return all(isinstance(f, AccelerationFrame | AngularRateFrame | AngleFrame | QuaternionFrame) for f in frames)


def test_rate_and_content_commands_need_the_unlock(cfg: AetConfig) -> None:
    async def main() -> None:
        async with imu_rig(cfg) as rig:
            await rig.send(encode_output_rate(50.0))  # locked: ignored
            assert rig.device.rate_hz == 200.0 and rig.emulator.counters.commands_refused == 1
            await rig.send(*configure_sequence(encode_output_rate(50.0)))
            assert rig.device.rate_hz == 50.0
            await rig.listen(0.05)
            assert len(await rig.frames(1.0)) == pytest.approx(4 * 50, abs=4)
            await rig.send(encode_unlock(), encode_content([FrameType.ANGLE]))
            await rig.listen(0.05)
            frames = await rig.frames(0.5)
            assert {type(f) for f in frames} == {AngleFrame} and len(frames) == pytest.approx(25, abs=2)

    run_virtual(main())


def test_baud_change_takes_effect_after_save(cfg: AetConfig) -> None:
    async def main() -> None:
        async with imu_rig(cfg) as rig:
            await rig.send(encode_unlock(), encode_baud(115200))
            assert len(await rig.frames(0.1)) > 50  # not saved yet: still 230400
            await rig.send(*configure_sequence(encode_baud(115200)))
            assert rig.device.baud == 115200
            await rig.listen(0.02)
            assert await rig.frames(0.2) == []  # the host at 230400 now hears garbage

    run_virtual(main())


def test_accelerometer_calibration_removes_the_bias(cfg: AetConfig) -> None:
    noise = ImuNoise(accel_noise_g=0.001, accel_bias_g=0.03, gyro_noise_dps=0.0, gyro_bias_dps=0.5, angle_noise_deg=0)

    def mean_acc(frames: list[WitFrame]) -> np.ndarray:
        return np.mean([f.acceleration_g for f in frames if isinstance(f, AccelerationFrame)], axis=0)

    async def main() -> None:
        async with imu_rig(cfg, noise=noise) as rig:
            before = mean_acc(await rig.frames(0.5))
            assert np.abs(before - [0.0, 0.0, 1.0]).max() > 0.01  # the unit's bias shows
            await rig.send(encode_unlock(), encode_calibration(Calibration.GYRO_ACC))
            await rig.send(encode_calibration(Calibration.NORMAL))
            after = mean_acc(await rig.frames(0.5))
            assert np.abs(after - [0.0, 0.0, 1.0]).max() < 0.002

    run_virtual(main())


def test_readaddr_answers_with_a_register_frame(cfg: AetConfig) -> None:
    async def main() -> None:
        async with imu_rig(cfg, rate=OutputRate.OFF) as rig:
            assert await rig.frames(0.2) == []  # output off
            rig.link.host.write(encode_unlock())
            rig.link.host.write(encode_read_registers(0x02))
            (reply,) = await rig.frames(0.05)
            assert isinstance(reply, RegisterValueFrame)
            assert reply.raw[:3] == (content_mask(STANDARD), OutputRate.OFF, BaudRate.B230400)

    run_virtual(main())


def test_fault_knobs_unplugged_stuck_bit_errors(cfg: AetConfig) -> None:
    async def main() -> None:
        async with imu_rig(cfg, physics=True, noise=ImuNoise()) as rig:
            rig.device.faults.unplugged = True
            assert await rig.frames(0.1) == []
            rig.device.faults.unplugged = False
            rig.device.faults.stuck = True
            frames = await rig.frames(0.1)
            assert len({f.raw for f in frames if isinstance(f, AngularRateFrame)}) == 1  # noise on, yet frozen
            rig.device.faults.stuck = False
            rig.device.faults.bit_error_rate = 0.01
            parser = WitParser()
            for _, data in await rig.listen(0.2):
                parser.feed(data)
            assert parser.counters.checksum_errors > 0 and parser.counters.frames > 0

    run_virtual(main())


def test_unlock_window_is_ten_seconds(cfg: AetConfig) -> None:
    async def main() -> None:
        async with imu_rig(cfg, rate=OutputRate.OFF) as rig:
            await rig.send(encode_unlock())
            await asyncio.sleep(9.5)
            await rig.send(encode_output_rate(OutputRate.HZ_5))
            assert rig.device.rate_hz == 5.0  # still inside the window
            await asyncio.sleep(1.0)
            await rig.send(encode_output_rate(OutputRate.HZ_10))
            assert rig.device.rate_hz == 5.0 and rig.emulator.counters.commands_refused == 1

    run_virtual(main())


def test_garbage_and_bad_commands_do_not_break_the_imu(cfg: AetConfig) -> None:
    rng = random.Random(3)

    async def main() -> None:
        async with imu_rig(cfg) as rig:
            await rig.send(encode_unlock(), encode_command(0x04, 0x0F), encode_save())  # BAUD 0x0F: no such code
            assert rig.device.baud == 230400
            for _ in range(100):
                rig.link.host.write(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 30))))
            await rig.listen(0.05)
            assert len(await rig.frames(0.1)) > 50

    run_virtual(main())
