"""ImuArray on scripted WitMotion IMUs over memory links, virtual time: stream, staleness, Modbus, commands."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

import numpy as np
import pytest

from aet_rt.config.devices import ImuConfig
from aet_rt.devices.imu_array import ImuArray
from aet_rt.devices.wit_imu import pitch_roll_from_quaternion
from aet_rt.kinematics.so3 import rot_x, rot_y, rot_z, zyx_pitch_roll
from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.state import DeviceState, StateStore
from aet_rt.transport import MemoryLink
from protocols.witmotion import Calibration, FrameType

from .scripted import ScriptedModbusImus, ScriptedWitStream

DEG = math.pi / 180
ANGLE_LSB = 180 / 32768 * DEG
RATE_LSB = 2000 / 32768 * DEG
ATTITUDES = [
    ((10.0, -20.0, 5.0), (30.0, -40.0, 0.0)),
    ((-45.0, 60.0, 0.0), (0.0, 90.0, 0.0)),
    ((170.0, -85.0, 0.0), (-100.0, 5.0, 1.0)),
]


def stream_config(disk: int, **kw: object) -> ImuConfig:
    return ImuConfig.model_validate({"disk": disk, "link": f"memory:imu{disk}", "baud": 230400, **kw})


@dataclass
class StreamRig:
    links: list[MemoryLink]
    fakes: list[ScriptedWitStream]
    array: ImuArray
    store: StateStore


@asynccontextmanager
async def stream_rig(**kw: object) -> AsyncIterator[StreamRig]:
    configs = [stream_config(d, **kw) for d in (1, 2, 3)]
    links = [MemoryLink(f"imu{d}", 230400) for d in (1, 2, 3)]
    for link in links:
        await link.open()
    fakes = [ScriptedWitStream(link.device, *ATTITUDES[k]) for k, link in enumerate(links)]
    store = StateStore()
    array = ImuArray(
        configs, [link.host for link in links], VirtualClock.current(), store.claim("imu", ImuArray.fields(configs))
    )
    tasks = [asyncio.create_task(f.run()) for f in fakes] + [asyncio.create_task(array.run())]
    try:
        yield StreamRig(links, fakes, array, store)
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        for link in links:
            await link.close()


def test_stream_samples_land_in_state_in_si_units() -> None:
    async def main() -> None:
        async with stream_rig() as rig:
            rig.fakes[1].noise = b"\x55\x53\x00garbage\xff"
            await asyncio.sleep(0.2)
            snap = rig.store.snapshot()
            for k, ((roll, pitch, _), (wx, wy, _)) in enumerate(ATTITUDES):
                disk = snap.end_disks[k]
                assert disk.valid and not disk.value.stale
                assert disk.value.roll_rad == pytest.approx(roll * DEG, abs=ANGLE_LSB)
                assert disk.value.pitch_rad == pytest.approx(pitch * DEG, abs=ANGLE_LSB)
                assert disk.value.roll_rate_rad_s == pytest.approx(wx * DEG, abs=RATE_LSB)
                assert disk.value.pitch_rate_rad_s == pytest.approx(wy * DEG, abs=RATE_LSB)
                imu = rig.array.imu(k + 1)
                assert imu.rate_hz == pytest.approx(200.0, rel=0.02)
                assert imu.health.state is DeviceState.OK
            assert rig.array.imu(2).record().counters["bytes_skipped"] > 0
            assert rig.array.imu(1).record().counters["bytes_skipped"] == 0

    run_virtual(main())


def test_unplugged_imu_goes_stale_alone_and_recovers() -> None:
    async def main() -> None:
        async with stream_rig() as rig:
            await asyncio.sleep(0.1)
            last = rig.store.snapshot().end_disks[1]
            rig.links[1].unplug()
            await asyncio.sleep(0.1)
            snap = rig.store.snapshot()
            assert snap.end_disks[1].value.stale
            assert snap.end_disks[1].stamp == pytest.approx(last.stamp, abs=0.006)
            assert not snap.end_disks[1].is_fresh(asyncio.get_running_loop().time(), 0.05)
            assert all(not snap.end_disks[k].value.stale for k in (0, 2))
            h = snap.health["imu2"].value
            assert h.state in (DeviceState.DEGRADED, DeviceState.FAILED) and "stale" in (h.last_error or "")
            await asyncio.sleep(0.5)
            assert rig.store.snapshot().health["imu2"].value.state is DeviceState.FAILED
            assert rig.array.imu(2).rate_hz == 0.0
            rig.links[1].replug()
            await asyncio.sleep(0.05)
            assert not rig.store.snapshot().end_disks[1].value.stale

    run_virtual(main())


def test_stream_link_closed_ends_only_that_imu() -> None:
    async def main() -> None:
        async with stream_rig() as rig:
            await asyncio.sleep(0.05)
            await rig.links[0].host.close()
            await asyncio.sleep(0.1)
            snap = rig.store.snapshot()
            assert snap.health["imu1"].value.state is DeviceState.FAILED
            assert "link lost" in (snap.health["imu1"].value.last_error or "")
            assert all(not snap.end_disks[k].value.stale for k in (1, 2))

    run_virtual(main())


def test_output_rate_command_verified_by_read_back_and_by_the_rate() -> None:
    async def main() -> None:
        async with stream_rig() as rig:
            await asyncio.sleep(0.05)
            result = await rig.array.set_output_rate(3, 100)
            assert result.ok and result.read_back == 0x09, result
            assert rig.fakes[2].commands[:3] == [(0x69, 0xB588), (0x03, 0x09), (0x00, 0x0000)]
            await asyncio.sleep(0.5)
            assert rig.array.imu(3).rate_hz == pytest.approx(100.0, rel=0.05)
            assert rig.array.imu(1).rate_hz == pytest.approx(200.0, rel=0.02)

    run_virtual(main())


def test_command_failures_are_reported_as_data() -> None:
    async def main() -> None:
        async with stream_rig() as rig:
            rig.fakes[0].ignore_writes.add(0x02)
            result = await rig.array.set_content(1, [FrameType.ANGLE, FrameType.ANGULAR_RATE])
            assert not result.ok and result.read_back == 0x1E and "sent 0x000C" in result.reason
            rig.fakes[1].answer_readaddr = False
            result = await rig.array.calibrate(2, Calibration.GYRO_ACC)
            assert not result.ok and "0x5F" in result.reason
            n = len(rig.fakes[2].commands)
            result = await rig.array.set_output_rate(3, 33)
            assert not result.ok and "unsupported output rate" in result.reason
            assert len(rig.fakes[2].commands) == n  # nothing was sent
            result = await rig.array.set_baud(3, 460800)
            assert not result.ok and "unverified" in result.reason
            assert (await rig.array.set_output_rate(7, 10)).reason == "no IMU on end disk 7"

    run_virtual(main())


def modbus_configs(rate: float = 50.0) -> list[ImuConfig]:
    return [
        ImuConfig.model_validate(
            {
                "disk": d,
                "protocol": "modbus",
                "link": "memory:imubus",
                "baud": 115200,
                "output_rate_hz": rate,
                "content": ["gyro", "angle"],
                "modbus_address": 0x4F + d,
            }
        )
        for d in (1, 2, 3)
    ]


@asynccontextmanager
async def modbus_rig(dead: set[int]) -> AsyncIterator[tuple[ScriptedModbusImus, ImuArray, StateStore]]:
    configs = modbus_configs()
    link = MemoryLink("imubus", 115200, half_duplex=True)
    await link.open()
    fake = ScriptedModbusImus(link.device, {}, dead=dead)
    for k, ((roll, pitch, _), (wx, wy, _)) in enumerate(ATTITUDES):
        fake.set_attitude(0x50 + k, roll, pitch, wx, wy)
    store = StateStore()
    pub = store.claim("imu", ImuArray.fields(configs))
    array = ImuArray(configs, [link.host] * 3, VirtualClock.current(), pub)
    tasks = [asyncio.create_task(fake.run()), asyncio.create_task(array.run())]
    try:
        yield fake, array, store
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await link.close()


def test_modbus_round_robin_with_one_address_missing() -> None:
    async def main() -> None:
        async with modbus_rig(dead={0x51}) as (fake, array, store):
            await asyncio.sleep(0.5)
            snap = store.snapshot()
            for k in (0, 2):
                (roll, pitch, _), (wx, wy, _) = ATTITUDES[k]
                v = snap.end_disks[k].value
                assert not v.stale
                assert v.roll_rad == pytest.approx(roll * DEG, abs=ANGLE_LSB)
                assert v.pitch_rad == pytest.approx(pitch * DEG, abs=ANGLE_LSB)
                assert v.pitch_rate_rad_s == pytest.approx(wy * DEG, abs=RATE_LSB)
                assert v.roll_rate_rad_s == pytest.approx(wx * DEG, abs=RATE_LSB)
                assert array.imu(k + 1).rate_hz == pytest.approx(50.0, rel=0.03)
            assert not snap.end_disks[1].valid
            h = snap.health["imu2"].value
            assert h.state is not DeviceState.OK and h.counters["timeouts"] >= 20
            reads = [r for r in fake.requests if r[1] == 3]
            assert {r[2:] for r in reads} == {(0x37, 9)}  # gyro + angle in one read
            addresses = [r[0] for r in reads[:9]]
            assert addresses == [0x50, 0x51, 0x52] * 3  # round robin

    run_virtual(main())


def test_modbus_command_acknowledged_and_read_back() -> None:
    async def main() -> None:
        async with modbus_rig(dead={0x52}) as (fake, array, _):
            await asyncio.sleep(0.05)
            result = await array.calibrate(1, Calibration.GYRO_ACC)
            assert result.ok and result.read_back == 1
            assert fake.registers[0x50][0x01] == 1
            result = await array.calibrate(3, Calibration.GYRO_ACC)
            assert not result.ok and "acknowledgement" in result.reason

    run_virtual(main())


def test_quaternion_to_pitch_roll_matches_zyx_and_a_real_capture() -> None:
    from scipy.spatial.transform import Rotation

    for yaw, pitch, roll in [(0.3, -0.7, 1.2), (-2.0, 1.4, -2.9), (0.0, 0.0, 0.0)]:
        R = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        p, r = pitch_roll_from_quaternion(w, x, y, z)
        ep, er = zyx_pitch_roll(R)
        assert p == pytest.approx(float(ep), abs=1e-9) and r == pytest.approx(float(er), abs=1e-9)
    p, r = pitch_roll_from_quaternion(0.99695, 0.02682, -0.01028, 0.07184)  # PROTOCOLS.md §2 capture
    assert np.degrees(r) == pytest.approx(2.98, abs=0.05) and np.degrees(p) == pytest.approx(-1.40, abs=0.05)


def test_quaternion_only_stream_gives_pitch_and_roll() -> None:
    async def main() -> None:
        async with stream_rig(content=["gyro", "quaternion"]) as rig:
            for fake in rig.fakes:
                fake.quaternion = True
            await asyncio.sleep(0.1)
            snap = rig.store.snapshot()
            for k, ((roll, pitch, _), _rates) in enumerate(ATTITUDES):
                v = snap.end_disks[k].value
                if abs(pitch) >= 89.0:
                    continue  # gimbal lock: roll is not defined there
                # q is quantised to 1/32768; near ±90° of pitch roll's error grows as 1/cos(pitch)
                tol = 1e-4 / math.cos(pitch * DEG)
                assert v.pitch_rad == pytest.approx(pitch * DEG, abs=tol)
                assert v.roll_rad == pytest.approx(roll * DEG, abs=tol)

    run_virtual(main())


def test_baud_change_verified_on_the_reopened_link() -> None:
    async def main() -> None:
        fast = MemoryLink("imu3_fast", 460800)
        await fast.open()
        fake = ScriptedWitStream(fast.device, *ATTITUDES[2])
        task = asyncio.create_task(fake.run())

        async def reopen(baud: int) -> MemoryLink:
            assert baud == 460800
            return fast.host  # type: ignore[return-value]

        try:
            async with stream_rig() as rig:
                rig.array._reopen[3] = reopen  # type: ignore[assignment]
                await asyncio.sleep(0.05)
                result = await rig.array.set_baud(3, 460800)
                assert result.ok, result
                assert rig.fakes[2].commands[1] == (0x04, 0x08)  # BAUD 460800 went to the old link
                await asyncio.sleep(0.1)
                assert not rig.store.snapshot().end_disks[2].value.stale
                assert rig.array.imu(3).health.state is DeviceState.OK
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            await fast.close()

    run_virtual(main())


def test_impossible_attitude_jump_is_refused_but_a_branch_flip_is_not() -> None:
    async def main() -> None:
        async with stream_rig() as rig:
            fake = rig.fakes[0]
            fake.attitude_deg = (0.0, 89.0, 0.0)
            await asyncio.sleep(0.05)
            # past 90° of pitch the IMU reports the other branch: (180° − pitch, roll ± 180°): a tiny real motion
            fake.attitude_deg = (-180.0, 89.5, 0.0)
            await asyncio.sleep(0.02)
            v = rig.store.snapshot().end_disks[0].value
            assert abs(v.roll_rad) == pytest.approx(math.pi, abs=ANGLE_LSB) and not v.stale
            assert "implausible" not in rig.array.imu(1).record().counters
            # a damaged frame: gravity 60° away within one 5 ms period
            fake.attitude_deg = (60.0, 30.0, 0.0)
            await asyncio.sleep(0.006)  # one or two samples
            assert abs(rig.store.snapshot().end_disks[0].value.roll_rad) == pytest.approx(math.pi, abs=ANGLE_LSB)
            assert 1 <= rig.array.imu(1).record().counters["implausible"] <= 2
            await asyncio.sleep(0.02)  # it keeps saying so: taken on the third sample
            assert rig.store.snapshot().end_disks[0].value.roll_rad == pytest.approx(60 * DEG, abs=ANGLE_LSB)
            assert rig.array.imu(1).record().counters["reseeds"] == 1

    run_virtual(main())


def test_modbus_late_response_is_not_taken_for_the_next_imu() -> None:
    """IMU 2 answers after its timeout, while IMU 3 is being polled: its values must not land on disk 3."""

    async def main() -> None:
        async with modbus_rig(dead=set()) as (fake, array, store):
            fake.slow[0x51] = 0.0045  # its response lands inside the next poll (timeout ~4.8 ms at 115200)
            await asyncio.sleep(0.3)
            snap = store.snapshot()
            (roll3, pitch3, _), _ = ATTITUDES[2]
            assert snap.end_disks[2].value.roll_rad == pytest.approx(roll3 * DEG, abs=ANGLE_LSB)
            assert snap.end_disks[2].value.pitch_rad == pytest.approx(pitch3 * DEG, abs=ANGLE_LSB)
            assert not snap.end_disks[1].valid
            assert array.imu(2).record().counters["timeouts"] >= 10
            late = sum(array.imu(k).record().counters.get("late", 0) for k in (1, 2, 3))
            assert late >= 10
            assert array.imu(3).health.state is DeviceState.OK

    run_virtual(main())
