"""SET_POSITION_TARGET_LOCAL_NED as PX4 reads it: each axis has its own ignore bit in type_mask, and clients
(MAVSDK, mavros) put NaN in the ignored fields. Offline: the decoder alone, on messages built by pymavlink."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from aet_rt.sim.flight_board.setpoints import IgnoredSetpointError, position_target

NAN = math.nan
Z, VX, VY, AX, AY, AZ, YAW, YAW_RATE = 4, 8, 16, 64, 128, 256, 1024, 2048


def _msg(mask: int, pos: tuple[float, float, float], vel: tuple[float, float, float]) -> mav.MAVLink_message:
    return mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, mask, *pos, *vel, NAN, NAN, NAN, NAN, NAN
    )


def test_xy_position_with_z_velocity() -> None:
    sp = position_target(_msg(Z | VX | VY | AX | AY | AZ | YAW | YAW_RATE, (1.0, 2.0, NAN), (NAN, NAN, -0.5)))
    assert sp.position is not None and sp.velocity is not None and sp.acceleration is None
    # NED (x north, y east, z down) → world ENU: east, north, up; the ignored NED z is the ENU up axis
    np.testing.assert_array_equal(sp.position[:2], [2.0, 1.0])
    assert math.isnan(sp.position[2])
    assert all(math.isnan(v) for v in sp.velocity[:2]) and sp.velocity[2] == pytest.approx(0.5)
    assert sp.yaw is None and sp.yaw_rate is None


def test_nan_in_a_used_field_is_refused_and_all_ignored_is_refused() -> None:
    with pytest.raises(IgnoredSetpointError, match="not finite"):
        position_target(_msg(Z | VX | VY | AX | AY | AZ | YAW | YAW_RATE, (NAN, 2.0, 0.0), (0.0, 0.0, 0.0)))
    with pytest.raises(IgnoredSetpointError, match="ignores"):
        position_target(_msg(0xFFF, (NAN, NAN, NAN), (NAN, NAN, NAN)))
