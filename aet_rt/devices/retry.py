"""The one place retry policy lives: transaction attempts, the in-cycle re-read budget, reconnect backoff.

Everything is bounded. A configuration transaction is tried ``1 + max_retries`` times; inside a control cycle a
missing reply may be re-read only while the cycle's remaining time covers the re-read's worst case, and at most
``max_retries_per_cycle`` times; a lost link is reopened with exponential backoff, a bounded number of times.
"""

from __future__ import annotations

from dataclasses import dataclass

from aet_rt.config.devices import RetryPolicy


@dataclass(frozen=True, slots=True)
class Backoff:
    """Reconnect delays: ``initial_s`` · ``factor``ⁿ capped at ``max_s``; ``max_attempts`` None = keep trying."""

    initial_s: float = 0.05
    factor: float = 2.0
    max_s: float = 2.0
    max_attempts: int | None = 10

    def delay(self, attempt: int) -> float:
        """Wait before reconnect attempt ``attempt`` (0-based)."""
        return float(min(self.max_s, self.initial_s * self.factor**attempt))

    def allows(self, attempt: int) -> bool:
        return self.max_attempts is None or attempt < self.max_attempts


@dataclass(frozen=True, slots=True)
class Retries:
    """Retry rules of one driver, built from the config's :class:`RetryPolicy`."""

    max_retries: int = 1
    max_retries_per_cycle: int = 0
    backoff: Backoff = Backoff()

    @classmethod
    def from_config(cls, policy: RetryPolicy, backoff: Backoff | None = None) -> Retries:
        return cls(policy.max_retries, policy.max_retries_per_cycle, backoff or Backoff())

    @property
    def attempts(self) -> int:
        """Tries of one configuration transaction (first try + retries)."""
        return 1 + self.max_retries

    def cycle_budget(self, deadline: float) -> CycleBudget:
        return CycleBudget(deadline, self.max_retries_per_cycle)


class CycleBudget:
    """In-cycle retries: allowed while both the count and the time until ``deadline`` last."""

    __slots__ = ("deadline", "remaining", "used")

    def __init__(self, deadline: float, max_retries: int) -> None:
        self.deadline = deadline
        self.remaining = max_retries
        self.used = 0

    def take(self, now: float, worst_case_s: float) -> bool:
        """Claim one retry costing at most ``worst_case_s``; False if it would not fit."""
        if self.remaining <= 0 or now + worst_case_s > self.deadline:
            return False
        self.remaining -= 1
        self.used += 1
        return True
