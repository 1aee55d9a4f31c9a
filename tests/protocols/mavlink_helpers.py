"""Reference frames for the MAVLink tests, produced by pymavlink's own send path (the independent side)."""

from __future__ import annotations

import io
import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega, common

KEY = bytes(range(32))
T0 = 300_000_000_000  # ~2025 in 10 µs ticks since 2015


def reference_link(dialect: Any = common, src: tuple[int, int] = (1, 1)) -> tuple[Any, io.BytesIO]:
    out = io.BytesIO()
    mav = dialect.MAVLink(out, src[0], src[1])
    return mav, out


def flight_messages(mav: Any) -> list[Any]:
    """One of each message the flight link carries, with non-trivial values (PX4 and ArduPilot)."""
    return [
        mav.heartbeat_encode(2, 12, 0x81 | 0x08, 393216, 4, 3),
        mav.attitude_quaternion_encode(1234, 0.9987, 0.0262, -0.0436, 0.0087, 0.01, -0.02, 0.5, [1.0, 0.0, 0.0, 0.0]),
        mav.scaled_imu_encode(1235, 12, -8, -1003, 1, -2, 3, 201, -45, 388, 3712),
        mav.highres_imu_encode(
            9_000_001, 0.1, -0.2, -9.81, 0.01, 0.02, -0.03, 0.2, 0.0, 0.4, 1013.2, 0.1, 12.5, 31.0, 0x1FFF, 1
        ),
        mav.odometry_encode(
            9_000_002, 1, 8, 1.5, -2.25, -3.0, [0.99, 0.0, 0.1, 0.0], 0.3, 0.2, -0.1, 0.01, 0.02, 0.03,
            [math.nan] + [0.0] * 20, [0.5] * 21, 7, 3, 88,
        ),
        mav.set_attitude_target_encode(5000, 1, 1, 0x07, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.62),
        mav.command_long_encode(1, 1, 400, 0, 1.0, 21196.0, 0, 0, 0, 0, 0),
        mav.command_ack_encode(400, 0, 100, 7, 191, 1),
        mav.param_value_encode(b"COM_OF_LOSS_T", 1.0, 9, 1200, 17),
        mav.timesync_encode(0, 123456789),
    ]


def sent_bytes(dialect: Any = common, src: tuple[int, int] = (1, 1)) -> tuple[bytes, list[Any]]:
    """pymavlink ``send()`` of :func:`flight_messages`: the bytes and the sent message objects."""
    mav, out = reference_link(dialect, src)
    msgs = flight_messages(mav)
    for msg in msgs:
        mav.send(msg)
    return out.getvalue(), msgs


def ardupilot_bytes() -> bytes:
    """Messages only ArduPilot's dialect defines."""
    mav, out = reference_link(ardupilotmega)
    mav.send(mav.ahrs2_encode(0.1, -0.2, 1.5, 12.0, 473977420, 85461000))
    mav.send(mav.meminfo_encode(2048, 65535, 123456))
    return out.getvalue()


def fields_of(msg: Any) -> dict[str, Any]:
    """Field values comparable across dialect modules (NaN made comparable)."""
    def norm(v: Any) -> Any:
        if isinstance(v, float) and math.isnan(v):
            return "nan"
        if isinstance(v, list):
            return [norm(x) for x in v]
        return v

    return {name: norm(msg.format_attr(name)) for name in msg.get_fieldnames()}
