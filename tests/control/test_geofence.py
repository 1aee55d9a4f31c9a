from __future__ import annotations

import numpy as np

from aet_rt.control.geofence import Geofence

HOME = np.array([1.0, 2.0, 0.1])


def test_inside_outside_and_ceiling() -> None:
    fence = Geofence(radius_m=5.0, ceiling_m=3.0)
    assert fence.why_outside([4.0, 5.0, 2.0], HOME) is None
    assert "from home" in (fence.why_outside([7.0, 2.0, 1.0], HOME) or "")
    assert "above home" in (fence.why_outside([1.0, 2.0, 3.2], HOME) or "")


def test_no_home_no_fence_and_disabled() -> None:
    assert Geofence(radius_m=1.0).why_outside([50.0, 0.0, 0.0], None) is None
    assert Geofence(radius_m=1.0, enabled=False).why_outside([50.0, 0.0, 0.0], HOME) is None


def test_refuses_names_the_first_point_outside() -> None:
    reason = Geofence(radius_m=5.0).refuses([[1.0, 2.0, 1.0], [1.0, 9.0, 1.0]], HOME)
    assert reason is not None and reason.startswith("waypoint 2 is outside the geofence")
