"""LiDAR-inertial odometry emulator: MAVLink ODOMETRY on its own link at 200 Hz, with noise and latency.

Pose in MAV_FRAME_LOCAL_NED (origin where the emulator started, or a given origin), velocity and body rates in
the child frame MAV_FRAME_BODY_FRD, as PX4's EKF2 consumes external vision. ``time_usec`` is the measurement
instant; the frame leaves ``latency_s`` later, so a consumer can test its delayed-measurement handling. Noise is
white, seeded, and the covariances carry its variance.
"""

from __future__ import annotations

import asyncio
import random
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aet_rt.kinematics.mat3 import as_mat3, exp_rotation, mat_mul
from aet_rt.runtime.clock import Clock
from aet_rt.runtime.ticks import TickSource
from aet_rt.sim.flight_board.flight import Airframe
from aet_rt.sim.ned import FloatArray, quaternion_ned_rows
from aet_rt.transport import ByteStream
from protocols.mavlink import MavlinkCodec, SigningPolicy, dialect

D: Any = dialect
_DIAGONAL = (0, 6, 11, 15, 18, 20)  # the 6×6 upper triangle, row-major: indices of the diagonal


@dataclass(frozen=True, slots=True)
class OdometryNoise:
    """1σ white noise: position m, attitude rad (per axis), velocity m/s, body rate rad/s."""

    position_m: float = 0.01
    attitude_rad: float = 0.003
    velocity_m_s: float = 0.02
    rate_rad_s: float = 0.002


@dataclass(slots=True)
class OdometryFaults:
    output_lost: bool = False
    drop_fraction: float = 0.0
    jump_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # added to the reported position (world ENU): a relocalisation
    rng: random.Random = field(default_factory=lambda: random.Random(1))
    dropped: int = 0


class OdometryEmulator:
    """Streams ODOMETRY for an airframe at ``rate_hz`` with ``latency_s`` (see the module docstring)."""

    def __init__(
        self,
        airframe: Airframe,
        link: ByteStream,
        *,
        clock: Clock,
        rate_hz: float = 200.0,
        latency_s: float = 0.0,
        noise: OdometryNoise | None = None,
        seed: int = 0,
        system_id: int = 1,
        component_id: int = D.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY,
        origin: FloatArray | None = None,
        signing: SigningPolicy | None = None,
    ) -> None:
        if rate_hz <= 0 or latency_s < 0:
            raise ValueError(f"rate_hz must be > 0 and latency_s >= 0 (got {rate_hz}, {latency_s})")
        self.airframe = airframe
        self.link = link
        self.clock = clock
        self.rate_hz = rate_hz
        self.latency_s = latency_s
        self.noise = noise or OdometryNoise()
        self.codec = MavlinkCodec(system_id, component_id, signing=signing)
        self.origin = airframe.quad.state.position_m.copy() if origin is None else np.asarray(origin, dtype=float)
        self.faults = OdometryFaults()
        self.reset_counter = 0
        self.sent = 0
        self.boot_s: float | None = None
        self._rng = np.random.default_rng(seed)
        self._cov_for: OdometryNoise | None = None
        self._cov: tuple[list[float], list[float]] = ([], [])

    def relocalise(self, jump_m: FloatArray) -> None:
        """A map re-localisation: the pose jumps by ``jump_m`` (world) and reset_counter advances."""
        self.origin = self.origin - np.asarray(jump_m, dtype=float)
        self.reset_counter = (self.reset_counter + 1) & 0xFF

    async def run(self, boot_s: float | None = None, tick: TickSource | None = None) -> None:
        """Stream until cancelled; ``time_usec`` counts from ``boot_s`` (default: now).

        ``tick`` (a :class:`~aet_rt.runtime.ticks.VirtualTick` of period 1/rate on a virtual loop) emits from its
        callbacks instead of a task sleeping on the clock; a late wake-up emits once, as the sleeping loop does."""
        self.boot_s = self.clock.now() if boot_s is None else boot_s
        start = self.clock.now()
        if tick is not None:
            await self._ticked(tick, start)
            return
        n = 0
        while True:
            await self.clock.sleep_until(start + n / self.rate_hz)
            now = self.clock.now()
            n = max(n + 1, int((now - start) * self.rate_hz) + 1)  # late: skip, never burst
            self._emit(self.measure(now - self.boot_s))

    async def _ticked(self, tick: TickSource, start: float) -> None:
        loop = asyncio.get_running_loop()
        failed: asyncio.Future[None] = loop.create_future()
        boot = self.boot_s if self.boot_s is not None else start

        def on_tick(index: int, expirations: int) -> None:
            try:
                self._emit(self.measure(self.clock.now() - boot))
            except Exception as exc:  # surfaced in run(), not lost in the loop's exception handler
                if not failed.done():
                    failed.set_exception(exc)

        tick.start(loop, start, on_tick)
        try:
            await failed
        finally:
            tick.stop()

    def measure(self, t_s: float) -> Any:
        """The ODOMETRY message of the airframe's state now, stamped ``t_s`` (s since boot)."""
        s = self.airframe.quad.state
        nz, sig = self._rng.standard_normal(12).tolist(), self.noise
        # Scalar 3-vector algebra: numpy's per-call overhead dominates the arithmetic at 200 Hz.
        px, py, pz = (s.position_m - self.origin).tolist()
        jx, jy, jz = self.faults.jump_m
        px, py, pz = px + jx, py + jy, pz + jz
        lin, ang = sig.position_m, sig.attitude_rad
        position = (py + lin * nz[0], px + lin * nz[1], -pz + lin * nz[2])  # ENU → NED, then noise
        r = s.attitude.ravel().tolist()
        R = mat_mul(as_mat3(r), exp_rotation(ang * nz[3], ang * nz[4], ang * nz[5]))
        vx, vy, vz = s.velocity_m_s.tolist()
        bx, by, bz = (r[0] * vx + r[3] * vy + r[6] * vz, r[1] * vx + r[4] * vy + r[7] * vz,
                      r[2] * vx + r[5] * vy + r[8] * vz)  # fmt: skip
        vel, rate = sig.velocity_m_s, sig.rate_rad_s
        velocity = (bx + vel * nz[6], -by + vel * nz[7], -bz + vel * nz[8])  # FLU → FRD, then noise
        wx, wy, wz = s.rates_rad_s.tolist()
        rates = (wx + rate * nz[9], -wy + rate * nz[10], -wz + rate * nz[11])
        pose_cov, vel_cov = self._covariances()
        return D.MAVLink_odometry_message(
            round(t_s * 1e6), D.MAV_FRAME_LOCAL_NED, D.MAV_FRAME_BODY_FRD, *position,
            quaternion_ned_rows(R), *velocity, *rates,
            pose_cov, vel_cov, self.reset_counter, D.MAV_ESTIMATOR_TYPE_LIDAR, 100,
        )  # fmt: skip

    def _covariances(self) -> tuple[list[float], list[float]]:
        sig = self.noise
        if self._cov_for is not sig:  # noise is frozen: the covariances change only with the object
            self._cov = (_covariance(sig.position_m, sig.attitude_rad), _covariance(sig.velocity_m_s, sig.rate_rad_s))
            self._cov_for = sig
        return list(self._cov[0]), list(self._cov[1])

    def _emit(self, msg: Any) -> None:
        f = self.faults
        if f.output_lost or not self.link.is_open:
            return
        frame = self.codec.encode(msg)
        if f.drop_fraction > 0.0 and f.rng.random() < f.drop_fraction:
            f.dropped += 1
            return
        self.sent += 1
        if self.latency_s > 0.0:
            asyncio.get_running_loop().call_later(self.latency_s, self._write, frame)
        else:
            self.link.write(frame)

    def _write(self, frame: bytes) -> None:
        if self.link.is_open:
            self.link.write(frame)


def _covariance(linear: float, angular: float) -> list[float]:
    """21-element upper-triangular 6×6 covariance with the given 1σ on the diagonal."""
    cov = [0.0] * 21
    for k, index in enumerate(_DIAGONAL):
        cov[index] = (linear if k < 3 else angular) ** 2
    return cov
