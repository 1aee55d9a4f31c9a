"""Health of a MAVLink link as data (heartbeat age, fault counters, state), and signing from the config."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from aet_rt.config.devices import SigningConfig as SigningSection
from aet_rt.state import NEVER, DeviceHealth, DeviceState, Fields, Publisher
from protocols.mavlink import MavlinkCounters, SigningConfig, signing_timestamp

CODEC_FAULTS = ("checksum_errors", "lost", "signature_failures", "unsigned_refused", "bytes_skipped", "truncated",
                "rejected", "internal_errors")
DRIVER_FAULTS = ("ack_timeouts", "tx_errors", "bad_values", "internal_errors", "param_timeouts")
DEGRADED_HOLD_S = 1.0
"""A fault keeps the link DEGRADED this long after it was counted."""


class SigningSetupError(ValueError):
    """The signing section cannot be turned into a key and a clock."""


def _read_key(section: SigningSection) -> bytes:
    if section.key_hex is not None:
        return bytes.fromhex(section.key_hex)
    assert section.key_file is not None
    try:
        raw = Path(section.key_file).read_bytes()
    except OSError as exc:
        raise SigningSetupError(f"signing.key_file {section.key_file}: {exc.strerror}") from None
    if len(raw) == 32:
        return raw
    text = raw.decode("ascii", errors="replace").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise SigningSetupError(f"signing.key_file {section.key_file}: needs 32 raw bytes or 64 hex digits")
    return key


def signing_from_config(section: SigningSection, unix_time: Callable[[], float] | None) -> SigningConfig | None:
    """The codec's signing policy; timestamps come from ``unix_time`` (the runtime's clock mapped to Unix time)."""
    if not section.enabled:
        return None
    if unix_time is None:
        raise SigningSetupError("signing enabled: FlightLink needs unix_time (clock → Unix seconds) for timestamps")
    clock = unix_time
    return SigningConfig(_read_key(section), section.link_id, lambda: signing_timestamp(clock()),
                         require_signed=section.require_signed)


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
