"""The replay's errors: one base, so that ``aet-replay`` reports any of them the same way (exit 2)."""

from __future__ import annotations


class ReplayError(Exception):
    """A recording cannot be replayed; the message says why."""


class RecordingUnreadable(ReplayError):
    """Not an MCAP, or one without the channels a replay needs (``/run/start``)."""


class NotReplayable(ReplayError):
    """Readable, but it lacks an input the runtime's decisions depend on (or ``--set`` names no config key)."""
