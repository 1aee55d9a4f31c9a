"""Errors of the kinematics layer: bad inputs are refused with a typed error naming the argument and the reason."""

from __future__ import annotations


class KinematicsError(Exception):
    """Base class of every error raised by aet_rt.kinematics."""


class KinematicsInputError(KinematicsError, ValueError):
    """An argument has the wrong shape, is not finite, or is otherwise unusable."""

    def __init__(self, argument: str, reason: str) -> None:
        self.argument = argument
        self.reason = reason
        super().__init__(f"{argument}: {reason}")
