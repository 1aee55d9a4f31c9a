"""The geofence: a vertical cylinder around home with a ceiling (world frame, z up), in metres.

Two uses: a waypoint or target outside it is refused at the command, before it reaches the supervisor; a vehicle
found outside it (drift, a bad estimate, wind) is a failsafe (:mod:`aet_rt.control.failsafes`). Home is where the
vehicle armed; before that there is nothing to measure from, so nothing is refused and nothing is breached.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from aet_rt.control.uav import FloatArray


@dataclass(frozen=True, slots=True)
class Geofence:
    radius_m: float = 20.0
    ceiling_m: float = 10.0  # above home
    enabled: bool = True

    def why_outside(self, point: Sequence[float] | FloatArray, home: FloatArray | None) -> str | None:
        if not self.enabled or home is None:
            return None
        offset = np.asarray(point, dtype=np.float64) - home
        horizontal = math.hypot(float(offset[0]), float(offset[1]))
        if horizontal > self.radius_m:
            return f"{horizontal:.1f} m from home (fence radius {self.radius_m:g} m)"
        if float(offset[2]) > self.ceiling_m:
            return f"{float(offset[2]):.1f} m above home (ceiling {self.ceiling_m:g} m)"
        return None

    def refuses(self, points: Sequence[Sequence[float]], home: FloatArray | None) -> str | None:
        """The reason the first point outside the fence is refused, or None."""
        for i, point in enumerate(points):
            why = self.why_outside(point, home)
            if why is not None:
                return f"waypoint {i + 1} is outside the geofence: {why}"
        return None
