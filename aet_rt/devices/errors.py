"""Errors of the device layer. Faults of the devices themselves are data (health, counters), never these:
they are raised only for a caller's mistake (an argument of the wrong shape, a driver used before it is set up)."""

from __future__ import annotations


class DeviceError(Exception):
    """Base of every error raised by :mod:`aet_rt.devices`."""


class DriverArgumentError(DeviceError, ValueError):
    """An argument a driver cannot accept (goal speeds of the wrong shape, not one link per IMU): ``argument``
    names it, ``reason`` says why."""

    def __init__(self, argument: str, value: object, reason: str) -> None:
        self.argument = argument
        self.value = value
        self.reason = reason
        super().__init__(f"{argument}={value!r}: {reason}")


class DriverStateError(DeviceError, RuntimeError):
    """A driver method called in a state that does not allow it (e.g. ``run()`` twice)."""
