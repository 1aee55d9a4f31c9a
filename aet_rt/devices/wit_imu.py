"""One end-disk WitMotion IMU as the runtime sees it: latest attitude, freshness, rate estimate, health.

Transport-free: the stream reader (:mod:`aet_rt.devices.imu_array`) and the Modbus poller
(:mod:`aet_rt.devices.imu_modbus`) feed it samples with their arrival time; it publishes
:class:`EndDiskAttitude` and its :class:`DeviceHealth`.

Rates are the gyro's body rates about the disk's y (pitch) and x (roll) axes, as the authors' logs record them
(``endN_wy/wx``), not derivatives of the Euler angles: those are singular at ±90° of pitch, which the end disks
reach.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from aet_rt.config.devices import ImuConfig
from aet_rt.devices.health import HealthTracker
from aet_rt.state import NEVER, DeviceHealth, EndDiskAttitude, Fields, Publisher
from protocols.stream import ParserCounters

MAX_DISK_RATE_RAD_S = 20.0
"""Far above the end disks' ~1.6 rad/s: an attitude that moved faster came from a damaged frame."""
ATTITUDE_SLACK_RAD = 0.05
RESEED_AFTER = 3
_RATE_EMA = 0.05  # weight of one new interval in the period estimate (~20-sample memory)
_HEALTH_EVERY = 20  # samples between periodic health publications


@dataclass(frozen=True, slots=True)
class ImuCommandResult:
    """Outcome of a command sent to one IMU: ``ok`` only when verified; ``reason`` says how or why not."""

    disk: int
    command: str
    ok: bool
    reason: str
    read_back: int | None = None


def _gravity(pitch: float, roll: float) -> tuple[float, float, float]:
    """u = Rᵀe_z of ZYX pitch/roll (as :func:`aet_rt.kinematics.so3.gravity_in_disk`, scalar)."""
    cp = math.cos(pitch)
    return (-math.sin(pitch), math.sin(roll) * cp, math.cos(roll) * cp)


def pitch_roll_from_quaternion(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """ZYX pitch and roll (rad) of the rotation q = (w, x, y, z), as the IMU's own angle output."""
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - x * z))))
    roll = math.atan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
    return pitch, roll


class WitImu:
    """State and bookkeeping of one IMU (see the module docstring)."""

    def __init__(self, config: ImuConfig, publisher: Publisher, name: str) -> None:
        self.config = config
        self.name = name
        self.index = config.disk - 1
        self._publisher = publisher
        self.health = HealthTracker(window=50, fail_after=20)
        self.parser_counters = ParserCounters()
        self.pitch = self.roll = math.nan
        self.pitch_rate = self.roll_rate = math.nan
        self.last_sample = NEVER
        self._period: float | None = None
        self._stale = False
        self._link_lost = False
        self.implausible_in_row = 0
        self._samples = 0
        self.register_frames: deque[tuple[float, tuple[int, int, int, int]]] = deque(maxlen=8)

    @property
    def rate_hz(self) -> float:
        """Achieved sample rate (EMA of the intervals between samples); 0 before two samples and while stale."""
        return 0.0 if not self._period or self._stale else 1.0 / self._period

    @property
    def stale(self) -> bool:
        return self._stale

    def on_rates(self, wx_rad_s: float, wy_rad_s: float) -> None:
        self.roll_rate, self.pitch_rate = wx_rad_s, wy_rad_s

    def on_sample(self, pitch: float, roll: float, now: float) -> None:
        """A complete attitude sample arrived at ``now``: publish it, unless it is physically impossible.

        The 8-bit frame sum passes one damaged frame in 256. A sample whose gravity direction (yaw- and
        branch-free, so the IMU's Euler branch flip past 90° of pitch is not a jump) moved faster than
        :data:`MAX_DISK_RATE_RAD_S` is refused; the third refusal in a row is taken (re-seeded)."""
        if not self._plausible(pitch, roll, now):
            self.implausible_in_row += 1
            self.health.count("implausible")
            if self.implausible_in_row < RESEED_AFTER:
                return
            self.health.count("reseeds")
        self.implausible_in_row = 0
        if self.last_sample != NEVER:
            dt = now - self.last_sample
            if dt > 0:
                self._period = dt if self._period is None else self._period + _RATE_EMA * (dt - self._period)
        self.pitch, self.roll, self.last_sample = pitch, roll, now
        was_stale, self._stale, self._link_lost = self._stale, False, False
        state = self.health.state
        self.health.good(now)
        self._publish_attitude(now)
        self._samples += 1
        if was_stale or state is not self.health.state or self._samples % _HEALTH_EVERY == 0:
            self.publish_health(now)

    def _plausible(self, pitch: float, roll: float, now: float) -> bool:
        if self.last_sample == NEVER or math.isnan(self.pitch):
            return True
        u, v = _gravity(pitch, roll), _gravity(self.pitch, self.roll)
        dot = max(-1.0, min(1.0, u[0] * v[0] + u[1] * v[1] + u[2] * v[2]))
        return math.acos(dot) <= ATTITUDE_SLACK_RAD + MAX_DISK_RATE_RAD_S * (now - self.last_sample)

    def link_lost(self, reason: str, now: float) -> None:
        """The IMU's link is gone for good: FAILED with that reason, attitude flagged stale."""
        self._link_lost = True
        self.health.lost(f"link lost: {reason}")
        self._mark_stale()
        self.publish_health(now)

    def check(self, now: float) -> None:
        """Watchdog: flag the IMU stale when no sample came for ``stale_timeout_s``."""
        if self._link_lost or now - self.last_sample <= self.config.stale_timeout_s:
            return
        age = "never" if self.last_sample == NEVER else f"{now - self.last_sample:.3f} s ago"
        self.health.bad(f"stale: last sample {age}", "stale_checks")
        self._mark_stale()
        self.publish_health(now)

    def _mark_stale(self) -> None:
        if not self._stale:
            self._stale = True
            self.health.count("stale_events")
            if self.last_sample != NEVER:
                self._publish_attitude(self.last_sample)

    def record(self) -> DeviceHealth:
        extra = self.parser_counters.as_dict()
        extra["rate_mhz"] = round(self.rate_hz * 1000)
        return self.health.record(extra)

    def publish_health(self, now: float) -> None:
        self._publisher.publish(Fields.health(self.name), self.record(), now)

    def _publish_attitude(self, stamp: float) -> None:
        record = EndDiskAttitude(self.pitch, self.roll, self.pitch_rate, self.roll_rate, self._stale)
        self._publisher.publish(Fields.end_disk(self.index), record, stamp)
