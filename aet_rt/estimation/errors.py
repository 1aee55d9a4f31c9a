"""Errors of the estimation layer: bad inputs are refused with a typed error naming the argument.

Estimators never raise for bad *data* (outliers are gated and counted); they raise for inputs that are malformed
(wrong shape, NaN/inf, time running backwards) — a bug upstream, never something to fuse.
"""

from __future__ import annotations


class EstimationError(Exception):
    """Base of every error raised by :mod:`aet_rt.estimation`."""


class EstimatorInputError(EstimationError, ValueError):
    """An input has the wrong shape, is not finite, or is out of its domain."""

    def __init__(self, argument: str, value: object, reason: str) -> None:
        self.argument = argument
        self.value = value
        self.reason = reason
        super().__init__(f"{argument}={value!r}: {reason}")


class EstimatorTimeError(EstimationError, ValueError):
    """A timestamp goes backwards (the clock is monotonic, so this is a caller's bug)."""

    def __init__(self, argument: str, value: float, last: float) -> None:
        self.argument = argument
        self.value = value
        self.last = last
        super().__init__(f"{argument}={value!r} is before the last time {last!r}")
