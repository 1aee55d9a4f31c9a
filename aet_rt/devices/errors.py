"""Errors of the device layer. Faults of the devices themselves are data (health, counters), never these:
they are raised only for a caller's mistake (a command of the wrong shape, a driver used before it is set up)."""

from __future__ import annotations


class DeviceError(Exception):
    """Base of every error raised by :mod:`aet_rt.devices`."""


class CommandError(DeviceError, ValueError):
    """A command a driver cannot accept: ``argument`` names what is wrong, ``reason`` says why."""

    def __init__(self, argument: str, value: object, reason: str) -> None:
        self.argument = argument
        self.value = value
        self.reason = reason
        super().__init__(f"{argument}={value!r}: {reason}")


class DriverStateError(DeviceError, RuntimeError):
    """A driver method called in a state that does not allow it (e.g. ``run()`` twice)."""
