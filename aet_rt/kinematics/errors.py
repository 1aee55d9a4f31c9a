"""Errors of the kinematics layer.

One input-error type for the whole layer: :class:`KinematicsInputError` (argument, reason), shared with the
calibration side (motor map, attitude), which defines it in :mod:`aet_rt.kinematics.calibration_errors`. It is a
``ValueError``; every kinematics error derives from :class:`KinematicsError` or that input error.
"""

from __future__ import annotations

from aet_rt.kinematics.calibration_errors import CalibrationError, KinematicsInputError

__all__ = ["CalibrationError", "KinematicsError", "KinematicsInputError"]


class KinematicsError(Exception):
    """Base of the non-input errors of FK/IK/workspace."""
