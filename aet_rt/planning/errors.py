"""Errors of the planning layer: one base class, bad arguments reported with the argument's name."""

from __future__ import annotations


class PlanningError(Exception):
    """Base class of everything the planners raise."""


class PlanningInputError(PlanningError, ValueError):
    """An argument the planner cannot use (wrong shape, non-finite, non-positive duration, out of limits)."""

    def __init__(self, argument: str, reason: str) -> None:
        super().__init__(f"{argument}: {reason}")
        self.argument = argument
        self.reason = reason
