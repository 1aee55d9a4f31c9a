"""Health of a MAVLink link as data (heartbeat age, fault counters, state)."""

from __future__ import annotations

import math
from collections import Counter

from aet_rt.state import NEVER, DeviceHealth, DeviceState, Fields, Publisher
from aet_rt.transport import ByteStream
from protocols.mavlink import MavlinkCounters

CODEC_FAULTS = ("checksum_errors", "lost", "signature_failures", "unsigned_refused", "bytes_skipped", "truncated",
                "rejected", "internal_errors")
DRIVER_FAULTS = ("ack_timeouts", "tx_errors", "bad_values", "internal_errors", "param_timeouts")
DEGRADED_HOLD_S = 1.0
"""A fault keeps the link DEGRADED this long after it was counted."""


class LinkHealth:
    """Turns heartbeats, link state and counters into the link's :class:`DeviceHealth` record."""

    def __init__(
        self,
        name: str,
        pub: Publisher,
        codec_counters: MavlinkCounters,
        counters: Counter[str],
        heartbeat_timeout_s: float,
    ) -> None:
        self._key = Fields.health(name)
        self._pub = pub
        self._codec = codec_counters
        self._counters = counters
        self._timeout = heartbeat_timeout_s
        self.last_heartbeat = NEVER
        self.last_error: str | None = None
        self.state = DeviceState.ABSENT
        self._lost = False
        self._faults_seen = 0
        self._degraded_until = NEVER

    def heartbeat(self, now: float) -> bool:
        """Record a heartbeat; True if it ends a loss."""
        recovered = self._lost
        self._lost = False
        self.last_heartbeat = now
        if recovered:
            self._counters["heartbeat_recoveries"] += 1
        return recovered

    def age(self, now: float) -> float:
        return math.inf if self.last_heartbeat == NEVER else now - self.last_heartbeat

    def note_error(self, text: str) -> None:
        self.last_error = text

    def fail(self, now: float, reason: str) -> None:
        self.last_error = reason
        self._publish(DeviceState.FAILED if self.last_heartbeat != NEVER else DeviceState.ABSENT, now)

    def counters(self) -> dict[str, int]:
        merged = self._codec.as_dict()
        for key, value in self._counters.items():
            merged[key] = merged.get(key, 0) + value if key == "internal_errors" else value
        return merged

    def evaluate(self, now: float, connected: bool) -> str | None:
        """Publish the current health; returns ``"lost"`` on the evaluation that detects a heartbeat loss."""
        faults = sum(getattr(self._codec, k) for k in CODEC_FAULTS) + sum(self._counters[k] for k in DRIVER_FAULTS)
        if faults > self._faults_seen:
            self._faults_seen = faults
            self._degraded_until = now + DEGRADED_HOLD_S
        event = None
        if self.last_heartbeat == NEVER:
            state = DeviceState.ABSENT
        elif not connected or self.age(now) > self._timeout:
            state = DeviceState.FAILED
            if not self._lost:
                self._lost = True
                self._counters["heartbeat_losses"] += 1
                self.last_error = "no heartbeat" if connected else (self.last_error or "link down")
                event = "lost"
        elif now < self._degraded_until:
            state = DeviceState.DEGRADED
        else:
            state = DeviceState.OK
        self._publish(state, now)
        return event

    def _publish(self, state: DeviceState, now: float) -> None:
        self.state = state
        record = DeviceHealth(state, self.counters(), self.last_error, self.last_heartbeat)
        self._pub.publish(self._key, record, now)


PIN_COUNTERS = {"rx_foreign": "foreign_datagrams", "rx_unadmitted": "unadmitted_datagrams", "repins": "peer_repins"}
"""A pinned UDP link's drops, shown in the link's health under these names (not faults: another's traffic)."""


class PinCounts:
    """A pinned UDP link's drops in a driver's counters, summed over the links it has had (one per connection)."""

    def __init__(self, into: Counter[str]) -> None:
        self._into = into
        self._closed: Counter[str] = Counter()
        self._link: ByteStream | None = None

    def attach(self, link: ByteStream) -> None:
        self._link = link

    def detach(self) -> None:
        self.update()
        self._closed = Counter({name: self._into[name] for name in PIN_COUNTERS.values()})
        self._link = None

    def update(self) -> None:
        if self._link is None:
            return
        counts = self._link.counters
        for field, name in PIN_COUNTERS.items():
            value = int(getattr(counts, field, 0))
            if value or name in self._into:
                self._into[name] = self._closed[name] + value
