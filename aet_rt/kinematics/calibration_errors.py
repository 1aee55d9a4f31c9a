"""Errors of the calibration side of the kinematics layer (motor map, attitude, log loading, fitting)."""

from __future__ import annotations


class CalibrationError(Exception):
    """Base of every error raised by the motor map, the log loader and the calibration fit."""


class KinematicsInputError(CalibrationError, ValueError):
    """An array argument has the wrong shape or holds NaN/inf (``argument`` names it)."""

    def __init__(self, argument: str, reason: str) -> None:
        self.argument = argument
        self.reason = reason
        super().__init__(f"{argument}: {reason}")


class LogFormatError(CalibrationError):
    """A log file cannot be read as the authors' CSV format (``path``; ``missing`` lists absent columns)."""

    def __init__(self, path: str, reason: str, missing: tuple[str, ...] = ()) -> None:
        self.path = path
        self.reason = reason
        self.missing = missing
        super().__init__(f"{path}: {reason}")


class FitError(CalibrationError):
    """A calibration fit could not be set up or did not converge."""
