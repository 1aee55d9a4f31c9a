"""Flight modes: the explicit table from aet-rt's mode names to PX4 and ArduPilot (Copter) custom modes.

PX4 packs its mode into ``custom_mode`` as ``main << 16 | sub << 24`` (px4_custom_mode.h) and takes
MAV_CMD_DO_SET_MODE as (base_mode, main, sub). ArduPilot takes (base_mode, custom mode number) and reports the
number itself. In both, base_mode carries MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128


class FlightMode(enum.StrEnum):
    """What the companion asks of the board, independent of the firmware."""

    OFFBOARD = "offboard"  # external setpoints: PX4 OFFBOARD, ArduPilot GUIDED
    OFFBOARD_NOGPS = "offboard_nogps"  # attitude setpoints only: PX4 OFFBOARD, ArduPilot GUIDED_NOGPS
    HOLD = "hold"  # PX4 AUTO.LOITER, ArduPilot LOITER
    POSITION = "position"  # PX4 POSCTL, ArduPilot POSHOLD
    ALTITUDE = "altitude"  # PX4 ALTCTL, ArduPilot ALT_HOLD
    STABILIZED = "stabilized"  # PX4 STABILIZED, ArduPilot STABILIZE
    LAND = "land"  # PX4 AUTO.LAND, ArduPilot LAND
    RTL = "rtl"  # PX4 AUTO.RTL, ArduPilot RTL


PX4_MAIN = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7,
            "RATTITUDE": 8}
PX4_AUTO_SUB = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6, "FOLLOW_TARGET": 8,
                "PRECLAND": 9}
ARDUCOPTER = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
              "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16,
              "BRAKE": 17, "THROW": 18, "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21}

PX4_MODES: dict[FlightMode, tuple[int, int]] = {
    FlightMode.OFFBOARD: (PX4_MAIN["OFFBOARD"], 0),
    FlightMode.OFFBOARD_NOGPS: (PX4_MAIN["OFFBOARD"], 0),
    FlightMode.HOLD: (PX4_MAIN["AUTO"], PX4_AUTO_SUB["LOITER"]),
    FlightMode.POSITION: (PX4_MAIN["POSCTL"], 0),
    FlightMode.ALTITUDE: (PX4_MAIN["ALTCTL"], 0),
    FlightMode.STABILIZED: (PX4_MAIN["STABILIZED"], 0),
    FlightMode.LAND: (PX4_MAIN["AUTO"], PX4_AUTO_SUB["LAND"]),
    FlightMode.RTL: (PX4_MAIN["AUTO"], PX4_AUTO_SUB["RTL"]),
}
"""aet-rt mode → PX4 (main mode, sub mode)."""

ARDUPILOT_MODES: dict[FlightMode, int] = {
    FlightMode.OFFBOARD: ARDUCOPTER["GUIDED"],
    FlightMode.OFFBOARD_NOGPS: ARDUCOPTER["GUIDED_NOGPS"],
    FlightMode.HOLD: ARDUCOPTER["LOITER"],
    FlightMode.POSITION: ARDUCOPTER["POSHOLD"],
    FlightMode.ALTITUDE: ARDUCOPTER["ALT_HOLD"],
    FlightMode.STABILIZED: ARDUCOPTER["STABILIZE"],
    FlightMode.LAND: ARDUCOPTER["LAND"],
    FlightMode.RTL: ARDUCOPTER["RTL"],
}
"""aet-rt mode → ArduCopter custom mode number."""


class UnsupportedAutopilot(ValueError):
    def __init__(self, autopilot: int) -> None:
        self.autopilot = autopilot
        super().__init__(f"no mode table for MAV_AUTOPILOT {autopilot} (known: PX4 12, ArduPilot 3)")


@dataclass(frozen=True, slots=True)
class SetModeParams:
    """param1..param3 of MAV_CMD_DO_SET_MODE."""

    base_mode: float
    custom_mode: float
    custom_sub_mode: float


def set_mode_params(mode: FlightMode, autopilot: int) -> SetModeParams:
    """DO_SET_MODE parameters for ``mode`` on the given MAV_AUTOPILOT."""
    if autopilot == MAV_AUTOPILOT_PX4:
        main, sub = PX4_MODES[mode]
        return SetModeParams(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return SetModeParams(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ARDUPILOT_MODES[mode], 0)
    raise UnsupportedAutopilot(autopilot)


def custom_mode_value(mode: FlightMode, autopilot: int) -> int:
    """The ``custom_mode`` a HEARTBEAT carries once the board is in ``mode``."""
    p = set_mode_params(mode, autopilot)
    if autopilot == MAV_AUTOPILOT_PX4:
        return int(p.custom_mode) << 16 | int(p.custom_sub_mode) << 24
    return int(p.custom_mode)


_PX4_MAIN_NAMES = {v: k for k, v in PX4_MAIN.items()}
_PX4_SUB_NAMES = {v: k for k, v in PX4_AUTO_SUB.items()}
_COPTER_NAMES = {v: k for k, v in ARDUCOPTER.items()}


def mode_name(autopilot: int, base_mode: int, custom_mode: int) -> str:
    """The firmware's own name of a HEARTBEAT's mode (``OFFBOARD``, ``AUTO.LOITER``, ``GUIDED``...)."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f"BASE:{base_mode & ~MAV_MODE_FLAG_SAFETY_ARMED}"
    if autopilot == MAV_AUTOPILOT_PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        name = _PX4_MAIN_NAMES.get(main, f"MAIN{main}")
        if main == PX4_MAIN["AUTO"]:
            name += "." + _PX4_SUB_NAMES.get(sub, f"SUB{sub}")
        return name
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return _COPTER_NAMES.get(custom_mode, f"MODE{custom_mode}")
    return f"CUSTOM:{custom_mode}"


def is_mode(mode: FlightMode, autopilot: int, base_mode: int, custom_mode: int) -> bool:
    """Whether a HEARTBEAT says the board is in ``mode``."""
    try:
        expected = custom_mode_value(mode, autopilot)
    except UnsupportedAutopilot:
        return False
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return False
    if autopilot == MAV_AUTOPILOT_PX4:
        return custom_mode & 0xFFFF0000 == expected
    return custom_mode == expected
