"""Odometry emulator: ODOMETRY at 200 Hz on its own link, frames, noise statistics, latency, faults."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np
import pytest

from aet_rt.kinematics.so3 import rot_z
from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.sim.flight_board.odometry import OdometryEmulator, OdometryNoise
from aet_rt.transport import MemoryLink
from protocols.mavlink import dialect
from tests.golden.seeded import assert_stored
from tests.sim.flight_board_rig import BareAirframe, GroundStation

D: Any = dialect
Body = Callable[[OdometryEmulator, GroundStation, VirtualClock], Awaitable[None]]


def odometry_run(body: Body, airframe: BareAirframe | None = None, **kwargs: Any) -> list[bytes]:
    """Run ``body`` with an emulator streaming on a MemoryLink; returns the raw frames the host received."""
    frames: list[bytes] = []

    async def main() -> None:
        clock = VirtualClock.current()
        link = await MemoryLink("odometry").open()
        air = airframe or BareAirframe()
        emulator = OdometryEmulator(air, link.device, clock=clock, **kwargs)
        host = GroundStation(link.host, clock)
        tasks = [asyncio.create_task(emulator.run()), asyncio.create_task(host.run())]
        try:
            await body(emulator, host, clock)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await link.close()
        frames.extend(bytes(m.get_msgbuf()) for _, m in host.heard)

    run_virtual(main())
    return frames


def _posed_airframe() -> BareAirframe:
    air = BareAirframe()
    s = air.quad.state
    s.attitude = rot_z(0.4)
    s.velocity_m_s = np.array([1.0, 0.5, -0.2])
    s.rates_rad_s = np.array([0.1, -0.2, 0.3])
    return air


def test_rate_frames_and_truth() -> None:
    async def body(emulator: OdometryEmulator, host: GroundStation, clock: VirtualClock) -> None:
        emulator.airframe.quad.state.position_m = np.array([1.0, 2.0, 3.0])  # after start: origin stays 0
        await clock.sleep(2.0)
        msgs = host.of("ODOMETRY")
        assert len(msgs) == pytest.approx(400, abs=1)
        m = msgs[-1]
        assert (m.frame_id, m.child_frame_id) == (D.MAV_FRAME_LOCAL_NED, D.MAV_FRAME_BODY_FRD)
        assert m.estimator_type == D.MAV_ESTIMATOR_TYPE_LIDAR
        assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -3.0))  # ENU → NED
        yaw_ned = math.atan2(2 * (m.q[0] * m.q[3] + m.q[1] * m.q[2]), 1 - 2 * (m.q[2] ** 2 + m.q[3] ** 2))
        assert yaw_ned == pytest.approx(math.pi / 2 - 0.4, abs=1e-6)
        body_flu = rot_z(0.4).T @ np.array([1.0, 0.5, -0.2])
        assert (m.vx, m.vy, m.vz) == pytest.approx((body_flu[0], -body_flu[1], 0.2), abs=1e-6)
        assert (m.rollspeed, m.pitchspeed, m.yawspeed) == pytest.approx((0.1, 0.2, -0.3), abs=1e-6)
        stamps = [x.time_usec for x in msgs]
        assert np.diff(stamps).tolist() == [5000] * (len(stamps) - 1)

    odometry_run(body, _posed_airframe(), noise=OdometryNoise(0.0, 0.0, 0.0, 0.0))


def test_noise_statistics_match_covariance() -> None:
    async def body(emulator: OdometryEmulator, host: GroundStation, clock: VirtualClock) -> None:
        await clock.sleep(5.0)
        msgs = host.of("ODOMETRY")
        xs = np.array([[m.x, m.y, m.z, m.vx, m.vy, m.vz] for m in msgs])
        sigma = xs.std(axis=0)
        assert sigma[:3] == pytest.approx([0.05] * 3, rel=0.1)
        assert sigma[3:] == pytest.approx([0.1] * 3, rel=0.1)
        m = msgs[0]
        assert [m.pose_covariance[i] for i in (0, 6, 11)] == pytest.approx([0.0025] * 3)
        assert [m.velocity_covariance[i] for i in (0, 6, 11)] == pytest.approx([0.01] * 3)
        assert m.pose_covariance[1] == 0.0

    odometry_run(body, noise=OdometryNoise(0.05, 0.01, 0.1, 0.01))


def test_seeded_noise_is_deterministic() -> None:
    async def body(emulator: OdometryEmulator, host: GroundStation, clock: VirtualClock) -> None:
        await clock.sleep(0.5)

    first = odometry_run(body, seed=7)
    assert first == odometry_run(body, seed=7)
    assert first != odometry_run(body, seed=8)
    assert_stored("sim.odometry.frames.seed7", first)


def test_latency_delays_frames_not_stamps() -> None:
    async def body(emulator: OdometryEmulator, host: GroundStation, clock: VirtualClock) -> None:
        await clock.sleep(1.0)
        delays = [t - m.time_usec * 1e-6 for t, m in host.heard]
        assert len(delays) == pytest.approx(200 - 9, abs=1)
        assert all(d == pytest.approx(0.045, abs=1e-6) for d in delays)

    odometry_run(body, latency_s=0.045)


def test_drop_output_loss_and_relocalise() -> None:
    async def body(emulator: OdometryEmulator, host: GroundStation, clock: VirtualClock) -> None:
        emulator.faults.drop_fraction = 0.25
        await clock.sleep(2.0)
        assert len(host.of("ODOMETRY")) == pytest.approx(300, abs=30)
        assert emulator.faults.dropped == pytest.approx(100, abs=30)
        emulator.faults.drop_fraction, emulator.faults.output_lost = 0.0, True
        n = len(host.heard)
        await clock.sleep(1.0)
        assert len(host.heard) == n
        emulator.faults.output_lost = False
        emulator.relocalise(np.array([0.0, 1.0, 0.0]))
        await clock.sleep(0.1)
        m = host.of("ODOMETRY")[-1]
        assert m.reset_counter == 1 and m.x == pytest.approx(1.0, abs=0.05)

    odometry_run(body)


def test_bad_configuration_refused() -> None:
    async def main() -> None:
        link = MemoryLink("odometry-bad")
        with pytest.raises(ValueError, match="rate_hz"):
            OdometryEmulator(BareAirframe(), link.device, clock=VirtualClock.current(), rate_hz=0.0)

    run_virtual(main())
