"""Health bookkeeping shared by the drivers: counters, a recent-outcome window, the state and its reason.

A :class:`HealthTracker` is fed outcomes (``good(now)``, ``bad(reason)``) and named counters; ``record()`` gives
the frozen :class:`~aet_rt.state.DeviceHealth` to publish. State rules, in order:

* forced by :meth:`~HealthTracker.lost` (link gone) or :meth:`~HealthTracker.absent` (never answered): FAILED /
  ABSENT until the next good outcome;
* never a good outcome: ABSENT;
* ``fail_after`` bad outcomes in a row: FAILED;
* any bad outcome among the last ``window`` outcomes: DEGRADED;
* otherwise OK.
"""

from __future__ import annotations

from collections import Counter, deque

from aet_rt.state import NEVER, DeviceHealth, DeviceState


class HealthTracker:
    """Counters and state of one device or link (mutable; its driver owns it)."""

    def __init__(self, window: int = 50, fail_after: int = 50) -> None:
        if window < 1 or fail_after < 1:
            raise ValueError(f"window and fail_after must be >= 1, got {window}, {fail_after}")
        self.counters: Counter[str] = Counter()
        self._recent: deque[bool] = deque(maxlen=window)
        self._bad_in_window = 0
        self._fail_after = fail_after
        self.consecutive_bad = 0
        self.last_good = NEVER
        self.last_error: str | None = None
        self._forced: DeviceState | None = None

    @property
    def bad_in_window(self) -> int:
        """Bad outcomes among the last ``window`` (the failsafe's missing-replies-in-a-window count)."""
        return self._bad_in_window

    def count(self, name: str, n: int = 1) -> None:
        if n:
            self.counters[name] += n

    def good(self, now: float) -> None:
        self._push(False)
        self.consecutive_bad = 0
        self.last_good = now
        self._forced = None

    def bad(self, reason: str, counter: str | None = None) -> None:
        self._push(True)
        self.consecutive_bad += 1
        self.last_error = reason
        if counter is not None:
            self.counters[counter] += 1

    def lost(self, reason: str) -> None:
        """The link or device is gone: FAILED until a good outcome."""
        self._forced = DeviceState.FAILED
        self.last_error = reason

    def absent(self, reason: str) -> None:
        """Never answered (e.g. at configuration): ABSENT until a good outcome."""
        self._forced = DeviceState.ABSENT
        self.last_error = reason

    def fail(self, reason: str) -> None:
        """Answered but unusable (wrong model, configuration refused): FAILED until a good outcome."""
        self.lost(reason)

    @property
    def recent_bad(self) -> int:
        """Bad outcomes among the last ``window``."""
        return self._bad_in_window

    @property
    def state(self) -> DeviceState:
        if self._forced is not None:
            return self._forced
        if self.last_good == NEVER:
            return DeviceState.ABSENT
        if self.consecutive_bad >= self._fail_after:
            return DeviceState.FAILED
        if self._bad_in_window:
            return DeviceState.DEGRADED
        return DeviceState.OK

    def record(self, extra: dict[str, int] | None = None) -> DeviceHealth:
        counters = dict(self.counters)
        counters["recent_bad"] = self._bad_in_window
        if extra:
            counters.update(extra)
        return DeviceHealth(self.state, counters, self.last_error, self.last_good)

    def _push(self, bad: bool) -> None:
        recent = self._recent
        if len(recent) == recent.maxlen and recent[0]:
            self._bad_in_window -= 1
        recent.append(bad)
        if bad:
            self._bad_in_window += 1
