"""Scheduler events: what the mode logic and the log see when timing goes wrong (failure is data)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class TicksSkipped:
    """Master ticks ``first .. first+count-1`` were not run (late wake-up or missed timer expirations)."""

    first: int
    count: int
    lateness_s: float


@dataclass(frozen=True, slots=True)
class TaskOverrun:
    """A task ran longer than its budget; ``consecutive`` counts overruns in a row, this one included."""

    task: str
    tick: int
    exec_s: float
    budget_s: float
    consecutive: int


@dataclass(frozen=True, slots=True)
class TaskShed:
    """A task was not run in its slot because the tick had already run into the next tick's deadline."""

    task: str
    tick: int


@dataclass(frozen=True, slots=True)
class TaskFailed:
    """A task raised; the loop went on. ``consecutive`` counts failures in a row."""

    task: str
    tick: int
    error: str
    consecutive: int


@dataclass(frozen=True, slots=True)
class TaskDisabled:
    """A task was disabled after ``failures`` consecutive exceptions (last one: ``error``) at ``time``."""

    task: str
    tick: int
    time: float
    failures: int
    error: str


@dataclass(frozen=True, slots=True)
class SideTaskFailed:
    """An async side task (status line, logger …) raised; the scheduler kept running."""

    task: str
    error: str


SchedulerEvent = TicksSkipped | TaskOverrun | TaskShed | TaskFailed | TaskDisabled | SideTaskFailed
