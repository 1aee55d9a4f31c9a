"""Errors of the runtime layer (clock, ticks, scheduler, offload)."""

from __future__ import annotations


class RuntimeLayerError(Exception):
    """Base of every error raised by ``aet_rt.runtime``."""


class TaskSpecError(RuntimeLayerError, ValueError):
    """A task table was refused at construction: names the task, the field and the reason."""

    def __init__(self, task: str, field: str, reason: str) -> None:
        self.task = task
        self.field = field
        self.reason = reason
        super().__init__(f"task {task!r}: {field}: {reason}")


class TickSourceError(RuntimeLayerError, OSError):
    """A tick source could not be created or armed (e.g. timerfd unavailable)."""


class VirtualTimeError(RuntimeLayerError):
    """Virtual time was misused: wrong loop, or the virtual loop has nothing left that could wake it."""
