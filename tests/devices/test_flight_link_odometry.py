"""OdometryLink: ODOMETRY on its own link, converted to ENU, stamped with the measurement time; freshness/loss."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import all as mavlink

from aet_rt.config.devices import OdometryConfig
from aet_rt.devices.flight_odometry import OdometryLink
from aet_rt.runtime.testing import VirtualClock, virtual_test
from aet_rt.state import DeviceState, Fields, StateStore
from aet_rt.transport import ByteStream, MemoryLink

S = math.sqrt(0.5)


class FakeOdometry:
    """A LiDAR-inertial odometry process: ODOMETRY at a fixed rate, measurement ``delay_s`` old when sent.

    ``clock_offset_s`` shifts its time base from the loop's; ``jitter`` adds per-sample extra delays.
    """

    def __init__(self, endpoint: ByteStream, *, rate_hz: float = 200.0, system: int = 1, component: int = 197,
                 delay_s: float = 0.015, clock_offset_s: float = 0.0) -> None:
        self.endpoint = endpoint
        self.mav = mavlink.MAVLink(None, system, component)
        self.period = 1.0 / rate_hz
        self.delay_s = delay_s
        self.clock_offset_s = clock_offset_s
        self.jitter: list[float] = []
        self.frame_id = mavlink.MAV_FRAME_LOCAL_NED
        self.child_frame_id = mavlink.MAV_FRAME_BODY_FRD
        self.position_ned = (1.0, 2.0, -3.0)
        self.q_ned = (1.0, 0.0, 0.0, 0.0)
        self.velocity = (1.0, 0.0, 0.0)  # in the child frame
        self.running = True
        self.measured: list[float] = []  # loop time each sent sample refers to
        self._timer: asyncio.TimerHandle | None = None

    def start(self) -> None:
        self._tick(asyncio.get_running_loop().time())

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()

    def _tick(self, due: float) -> None:
        if self.running:
            extra = self.jitter[len(self.measured) % len(self.jitter)] if self.jitter else 0.0
            measured = due - self.delay_s - extra
            self.measured.append(measured)
            usec = round((measured + self.clock_offset_s) * 1e6)
            msg = self.mav.odometry_encode(usec, self.frame_id, self.child_frame_id, *self.position_ned,
                                           list(self.q_ned), *self.velocity, 0.0, 0.0, 0.0,
                                           [math.nan] * 21, [math.nan] * 21, 0, mavlink.MAV_ESTIMATOR_TYPE_LIDAR, 90)
            self.endpoint.write(bytes(msg.pack(self.mav)))
            self.mav.seq = (self.mav.seq + 1) % 256
        self._timer = asyncio.get_running_loop().call_at(due + self.period, self._tick, due + self.period)


@dataclass
class OdoRig:
    store: StateStore
    wire: MemoryLink
    fake: FakeOdometry
    link: OdometryLink


@contextlib.asynccontextmanager
async def odo_rig(clock: VirtualClock, **fake_kwargs: float) -> AsyncIterator[OdoRig]:
    store = StateStore()
    wire = await MemoryLink("odometry", 921_600).open()
    fake = FakeOdometry(wire.device, **fake_kwargs)
    cfg = OdometryConfig(link="memory:odometry", baud=921_600, rate_hz=200.0, timeout_s=0.05)

    async def connect() -> ByteStream:
        return wire.host

    link = OdometryLink(cfg, store, clock, connect=connect)
    task = asyncio.create_task(link.run())
    fake.start()
    try:
        yield OdoRig(store, wire, fake, link)
    finally:
        fake.stop()
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await wire.close()


@virtual_test(start=100.0)  # a CLOCK_MONOTONIC-like time base: the sender stamps are positive
async def test_samples_converted_and_stamped_with_the_measurement_time(clock: VirtualClock) -> None:
    async with odo_rig(clock, delay_s=0.015) as rig:
        rig.fake.q_ned = (S, 0.0, 0.0, S)  # nose east
        rig.fake.velocity = (2.0, 0.5, -0.1)  # body FRD: forward, right, down
        await clock.sleep(0.5)
        odo = rig.store.get(Fields.ODOMETRY)
        assert odo.valid
        np.testing.assert_allclose(odo.value.position_m, [2.0, 1.0, 3.0])
        # forward = east (+x), right = south (−y), down = −z
        np.testing.assert_allclose(odo.value.velocity_m_s, [2.0, -0.5, 0.1], atol=1e-9)
        sample = rig.link.latest.value
        assert sample is not None
        # the sample sent at 100.5 s is still on the wire (2.7 ms at 921600 baud): the newest is the one before
        assert sample.stamp == pytest.approx(rig.fake.measured[-2], abs=1e-6)  # µs resolution of time_usec
        np.testing.assert_allclose(sample.quaternion, [1.0, 0.0, 0.0, 0.0], atol=1e-9)
        assert sample.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_LIDAR and sample.quality == 90
        assert rig.link.sender_clock.shared
        assert rig.link.delay(clock.now()) >= 0.015
        assert rig.store.get(Fields.health("odometry")).value.state is DeviceState.OK
        assert rig.link.counters["samples"] in (100, 101)


@virtual_test(start=100.0)  # a CLOCK_MONOTONIC-like time base: the sender stamps are positive
async def test_world_frame_velocity_and_enu_senders(clock: VirtualClock) -> None:
    async with odo_rig(clock) as rig:
        rig.fake.child_frame_id = mavlink.MAV_FRAME_LOCAL_NED
        rig.fake.velocity = (1.0, 2.0, 3.0)
        await clock.sleep(0.1)
        np.testing.assert_allclose(rig.store.get(Fields.ODOMETRY).value.velocity_m_s, [2.0, 1.0, -3.0])
        rig.fake.frame_id = rig.fake.child_frame_id = mavlink.MAV_FRAME_LOCAL_ENU
        await clock.sleep(0.1)
        np.testing.assert_allclose(rig.store.get(Fields.ODOMETRY).value.position_m, [1.0, 2.0, -3.0])
        np.testing.assert_allclose(rig.store.get(Fields.ODOMETRY).value.velocity_m_s, [1.0, 2.0, 3.0])


@virtual_test(start=100.0)  # a CLOCK_MONOTONIC-like time base: the sender stamps are positive
async def test_loss_within_the_timeout_and_recovery(clock: VirtualClock) -> None:
    async with odo_rig(clock) as rig:
        await clock.sleep(0.3)
        rig.fake.running = False
        health = Fields.health("odometry")
        while rig.store.get(health).value.state is not DeviceState.FAILED:
            await clock.sleep(0.001)
        last = rig.link.last_rx  # the sample sent at 100.3 s arrived 2.7 ms later
        assert 0.05 < clock.now() - last <= 0.05 + 0.025 + 1e-9  # timeout plus one watchdog period
        assert not rig.store.get(Fields.ODOMETRY).valid
        assert rig.store.get(health).value.counters["timeouts"] == 1
        rig.fake.running = True
        await clock.sleep(0.1)
        assert rig.store.get(Fields.ODOMETRY).valid
        assert rig.store.get(health).value.state in (DeviceState.OK, DeviceState.DEGRADED)


@virtual_test(start=100.0)  # a CLOCK_MONOTONIC-like time base: the sender stamps are positive
async def test_foreign_clock_offset_tracks_the_least_delayed_sample(clock: VirtualClock) -> None:
    async with odo_rig(clock, delay_s=0.010, clock_offset_s=3600.0) as rig:
        rig.fake.jitter = [0.0, 0.004, 0.001, 0.003]  # extra age per sample (less than a period: stamps stay ordered)
        await clock.sleep(0.2)
        assert rig.link.sender_clock.shared is False
        leads = []
        for _ in range(40):
            await clock.sleep(0.005)
            sample = rig.link.latest.value
            assert sample is not None
            leads.append(sample.stamp - (sample.time_usec * 1e-6 - 3600.0))
        # the common delay (10 ms + wire time) is not observable without a time sync; the varying part is kept
        # kept to the offset's allowed rise (100 ppm) over the 20 ms between least-delayed samples
        assert max(leads) - min(leads) < 2.5e-6
        assert 0.010 < leads[0] < 0.015


@virtual_test(start=100.0)  # a CLOCK_MONOTONIC-like time base: the sender stamps are positive
async def test_unsupported_frames_foreign_sources_and_corruption_are_counted(clock: VirtualClock) -> None:
    async with odo_rig(clock) as rig:
        await clock.sleep(0.05)
        rig.fake.frame_id = mavlink.MAV_FRAME_GLOBAL
        await clock.sleep(0.05)
        assert rig.link.counters["unsupported_frame"] >= 9
        rig.fake.frame_id = mavlink.MAV_FRAME_LOCAL_NED
        rig.fake.mav.srcComponent = 42
        await clock.sleep(0.05)
        assert rig.link.counters["frames_other_sources"] >= 9
        rig.fake.mav.srcComponent = 197
        rig.wire.to_host.bit_error_rate = 1e-4
        await clock.sleep(1.0)
        health = rig.store.get(Fields.health("odometry")).value
        assert health.counters["checksum_errors"] > 0 and health.state is DeviceState.DEGRADED
        assert rig.store.get(Fields.ODOMETRY).valid


@virtual_test(start=100.0)
async def test_reconnects_after_the_link_closes(clock: VirtualClock) -> None:
    wires: list[MemoryLink] = []
    fakes: list[FakeOdometry] = []

    async def connect() -> ByteStream:
        wire = await MemoryLink(f"odo{len(wires)}").open()
        wires.append(wire)
        fake = FakeOdometry(wire.device)
        fake.start()
        fakes.append(fake)
        return wire.host

    store = StateStore()
    cfg = OdometryConfig(link="memory:odo", rate_hz=200.0, timeout_s=0.05)
    link = OdometryLink(cfg, store, clock, connect=connect, reconnect_backoff_s=(0.2, 1.0))
    task = asyncio.create_task(link.run())
    try:
        await clock.sleep(0.3)
        wires[0].host.abort()
        await clock.sleep(0.1)
        assert store.get(Fields.health("odometry")).value.state is DeviceState.FAILED
        assert "link closed" in (link.last_error or "")
        await clock.sleep(0.3)
        assert len(wires) == 2 and store.get(Fields.ODOMETRY).valid
        assert store.get(Fields.health("odometry")).value.state in (DeviceState.OK, DeviceState.DEGRADED)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        for fake in fakes:
            fake.stop()
        for wire in wires:
            await wire.close()


@virtual_test(start=100.0)
async def test_signed_odometry_refuses_unsigned_samples(clock: VirtualClock, tmp_path: Path) -> None:
    from aet_rt.config.devices import SigningConfig as Section
    from aet_rt.devices.signing import SigningSetupError
    from tests.devices.fake_autopilot import write_key

    wire = await MemoryLink("odometry_signed").open()
    fake = FakeOdometry(wire.device)

    async def connect() -> ByteStream:
        return wire.host

    section = Section(enabled=True, key_file=write_key(tmp_path, bytes(range(32))))
    cfg = OdometryConfig(link="memory:odometry_signed", rate_hz=200.0, timeout_s=0.05, signing=section)
    store = StateStore()
    link = OdometryLink(cfg, store, clock, connect=connect, unix_time=lambda: 1_750_000_000.0 + clock.now())
    task = asyncio.create_task(link.run())
    fake.start()
    try:
        await clock.sleep(0.2)
        assert not store.get(Fields.ODOMETRY).valid
        health = store.get(Fields.health("odometry")).value
        assert health.state is DeviceState.ABSENT and health.counters["unsigned_refused"] >= 30
    finally:
        fake.stop()
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await wire.close()
    with pytest.raises(SigningSetupError, match="unix_time"):
        OdometryLink(cfg, StateStore(), clock, connect=connect)
