"""In-flight statistics: fixed log-scale histograms and per-task counters, no growing lists.

A ``LogHistogram`` spans 1 µs .. 1 s with ``per_decade`` buckets per decade (40 → each bucket 5.9 % wide), plus a
bucket for exact zeros (common on virtual time), one for (0, 1 µs) and an overflow bucket [1 s, ∞). Quantiles
interpolate geometrically inside a bucket and are clamped to the exact observed min/max, so their relative error is
below one bucket width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Percentiles:
    """Summary of one histogram (seconds)."""

    count: int
    p50: float
    p99: float
    max: float
    mean: float


class LogHistogram:
    """Fixed-size log-scale histogram of non-negative durations in seconds."""

    __slots__ = ("_counts", "_hi", "_lo", "_log_lo", "_n", "_per_decade", "_scale", "count", "max", "min", "total")

    def __init__(self, lo: float = 1e-6, hi: float = 1.0, per_decade: int = 40) -> None:
        if not (0 < lo < hi) or per_decade < 1:
            raise ValueError(f"bad histogram range lo={lo}, hi={hi}, per_decade={per_decade}")
        self._lo, self._hi, self._per_decade = lo, hi, per_decade
        self._n = math.ceil(math.log10(hi / lo) * per_decade - 1e-9)
        self._scale = per_decade / math.log(10.0)
        self._log_lo = math.log(lo)
        self.reset()

    def reset(self) -> None:
        self._counts = [0] * (self._n + 3)
        self.count = 0
        self.total = 0.0
        self.max = 0.0
        self.min = math.inf

    def add(self, x: float) -> None:
        """Record one sample; negatives count as 0."""
        if x <= 0.0:
            x, i = 0.0, 0
        elif x < self._lo:
            i = 1
        else:
            i = min(int((math.log(x) - self._log_lo) * self._scale) + 2, self._n + 2)
        self._counts[i] += 1
        self.count += 1
        self.total += x
        if x > self.max:
            self.max = x
        if x < self.min:
            self.min = x

    def _edges(self, i: int) -> tuple[float, float]:
        if i == 0:
            return 0.0, 0.0
        if i == 1:
            return 0.0, self._lo
        if i == self._n + 2:
            return self._hi, max(self.max, self._hi)
        lower = self._lo * 10.0 ** ((i - 2) / self._per_decade)
        return lower, self._lo * 10.0 ** ((i - 1) / self._per_decade)

    def quantile(self, q: float) -> float:
        """Estimated ``q``-quantile (0 ≤ q ≤ 1); 0.0 when empty."""
        if self.count == 0:
            return 0.0
        rank = min(max(q, 0.0), 1.0) * self.count
        seen = 0
        for i, c in enumerate(self._counts):
            if c and seen + c >= rank:
                lower, upper = self._edges(i)
                frac = (rank - seen) / c
                value = upper * frac if lower == 0.0 else lower * (upper / lower) ** frac
                return min(max(value, self.min), self.max)
            seen += c
        return self.max

    def summary(self) -> Percentiles:
        mean = self.total / self.count if self.count else 0.0
        return Percentiles(self.count, self.quantile(0.5), self.quantile(0.99), self.max if self.count else 0.0, mean)


@dataclass(frozen=True, slots=True)
class TaskSnapshot:
    """One task's statistics: lifetime counters plus the current window (since the last ``reset_window``)."""

    name: str
    rate_hz: float
    enabled: bool
    runs: int
    skips: int
    overruns: int
    consecutive_overruns: int
    max_consecutive_overruns: int
    exceptions: int
    consecutive_exceptions: int
    last_error: str | None
    window_s: float
    window_runs: int
    window_skips: int
    window_overruns: int
    achieved_hz: float
    lateness: Percentiles
    exec_time: Percentiles


class TaskStats:
    """Live, mutable statistics of one task (the scheduler writes, anyone may read)."""

    __slots__ = (
        "busy_s",
        "consecutive_exceptions",
        "consecutive_overruns",
        "exceptions",
        "exec_time",
        "last_error",
        "lateness",
        "max_consecutive_overruns",
        "overruns",
        "runs",
        "skips",
        "window_overruns",
        "window_runs",
        "window_skips",
        "window_start",
    )

    def __init__(self, window_start: float = 0.0) -> None:
        self.runs = self.skips = self.overruns = self.exceptions = 0
        self.consecutive_overruns = self.max_consecutive_overruns = self.consecutive_exceptions = 0
        self.last_error: str | None = None
        self.lateness = LogHistogram()
        self.exec_time = LogHistogram()
        self.reset_window(window_start)

    def reset_window(self, now: float) -> None:
        self.window_start = now
        self.window_runs = self.window_skips = self.window_overruns = 0
        self.busy_s = 0.0
        self.lateness.reset()
        self.exec_time.reset()

    def record_run(self, lateness: float, exec_s: float, overrun: bool) -> None:
        self.runs += 1
        self.window_runs += 1
        self.busy_s += exec_s
        self.lateness.add(lateness)
        self.exec_time.add(exec_s)
        if overrun:
            self.overruns += 1
            self.window_overruns += 1
            self.consecutive_overruns += 1
            self.max_consecutive_overruns = max(self.max_consecutive_overruns, self.consecutive_overruns)
        else:
            self.consecutive_overruns = 0

    def record_skips(self, n: int) -> None:
        self.skips += n
        self.window_skips += n

    def snapshot(self, name: str, rate_hz: float, enabled: bool, now: float) -> TaskSnapshot:
        window = max(now - self.window_start, 0.0)
        return TaskSnapshot(
            name=name,
            rate_hz=rate_hz,
            enabled=enabled,
            runs=self.runs,
            skips=self.skips,
            overruns=self.overruns,
            consecutive_overruns=self.consecutive_overruns,
            max_consecutive_overruns=self.max_consecutive_overruns,
            exceptions=self.exceptions,
            consecutive_exceptions=self.consecutive_exceptions,
            last_error=self.last_error,
            window_s=window,
            window_runs=self.window_runs,
            window_skips=self.window_skips,
            window_overruns=self.window_overruns,
            achieved_hz=self.window_runs / window if window > 0 else 0.0,
            lateness=self.lateness.summary(),
            exec_time=self.exec_time.summary(),
        )
