"""ArduCopter flavour of the emulated board: its parameter names and units, and what GUIDED does differently.

The flight core reads parameters by PX4 name in SI units; :data:`PX4_TO_ARDUPILOT` says which ArduCopter
parameter stands for each and the factor to SI (ArduCopter keeps speeds in cm/s and angles in centidegrees).
GUIDED (PX4's OFFBOARD here) needs no set-point stream before it is entered, position targets persist, an
attitude target older than GUID_TIMEOUT is replaced by a hold, and SET_ATTITUDE_TARGET's thrust is a climb rate
unless GUID_OPTIONS bit 3 is set (ArduCopter ``mode_guided.cpp``).
"""

from __future__ import annotations

from aet_rt.sim.flight_board.params import BoardParamType, ParamSpec

GUID_OPTION_THRUST = 8  # GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust, not a climb rate


def _f(name: str, default: float, lo: float, hi: float) -> ParamSpec:
    return ParamSpec(name, BoardParamType.REAL32, default, lo, hi)


def _i(name: str, default: int, lo: int, hi: int) -> ParamSpec:
    return ParamSpec(name, BoardParamType.INT32, float(default), float(lo), float(hi))


# Defaults and ranges from the ArduCopter 4.5 parameter reference.
ARDUPILOT_PARAMS: tuple[ParamSpec, ...] = (
    _f("GUID_TIMEOUT", 3.0, 0.1, 5.0),
    _i("GUID_OPTIONS", 0, 0, 2047),
    _f("PILOT_TKOFF_ALT", 0.0, 0.0, 1000.0),
    _f("WPNAV_SPEED", 1000.0, 10.0, 2000.0),
    _f("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0),
    _f("WPNAV_SPEED_DN", 150.0, 10.0, 500.0),
    _f("LAND_SPEED", 50.0, 30.0, 200.0),
    _f("DISARM_DELAY", 10.0, 0.0, 127.0),
    _f("ANGLE_MAX", 3000.0, 1000.0, 8000.0),
    _f("ATC_ANG_RLL_P", 4.5, 3.0, 12.0),
    _f("ATC_ANG_PIT_P", 4.5, 3.0, 12.0),
    _f("ATC_ANG_YAW_P", 4.5, 3.0, 12.0),
    _f("ATC_RATE_R_MAX", 0.0, 0.0, 1080.0),
    _f("ATC_RATE_P_MAX", 0.0, 0.0, 1080.0),
    _f("ATC_RATE_Y_MAX", 0.0, 0.0, 1080.0),
    _f("ATC_RAT_RLL_P", 0.135, 0.01, 0.5),
    _f("ATC_RAT_RLL_I", 0.135, 0.01, 2.0),
    _f("ATC_RAT_RLL_D", 0.0036, 0.0, 0.05),
    _f("ATC_RAT_PIT_P", 0.135, 0.01, 0.5),
    _f("ATC_RAT_PIT_I", 0.135, 0.01, 2.0),
    _f("ATC_RAT_PIT_D", 0.0036, 0.0, 0.05),
    _f("ATC_RAT_YAW_P", 0.18, 0.1, 2.5),
    _f("ATC_RAT_YAW_I", 0.018, 0.01, 1.0),
    _f("MOT_THST_HOVER", 0.35, 0.125, 0.6875),
    _i("FRAME_CLASS", 1, 0, 17),
    _i("FRAME_TYPE", 1, 0, 19),
    _i("ARMING_CHECK", 1, 0, 1048575),
    _i("FS_GCS_ENABLE", 0, 0, 7),
    _i("SYSID_THISMAV", 1, 1, 255),
    _f("BATT_CAPACITY", 3300.0, 0.0, 100000.0),
)

_NO_LIMIT_DEG_S = 220.0  # ATC_RATE_*_MAX = 0 means "no limit": use the airframe's own limit
PX4_TO_ARDUPILOT: dict[str, tuple[str, float]] = {
    "COM_OF_LOSS_T": ("GUID_TIMEOUT", 1.0),
    "MIS_TAKEOFF_ALT": ("PILOT_TKOFF_ALT", 0.01),
    "MPC_XY_VEL_MAX": ("WPNAV_SPEED", 0.01),
    "MPC_TKO_SPEED": ("WPNAV_SPEED_UP", 0.01),
    "MPC_LAND_SPEED": ("LAND_SPEED", 0.01),
    "COM_DISARM_LAND": ("DISARM_DELAY", 1.0),
    "COM_DISARM_PRFLT": ("DISARM_DELAY", 1.0),
    "MPC_TILTMAX_AIR": ("ANGLE_MAX", 0.01),
    "MC_ROLL_P": ("ATC_ANG_RLL_P", 1.0),
    "MC_PITCH_P": ("ATC_ANG_PIT_P", 1.0),
    "MC_YAW_P": ("ATC_ANG_YAW_P", 1.0),
    "MC_ROLLRATE_MAX": ("ATC_RATE_R_MAX", 1.0),
    "MC_PITCHRATE_MAX": ("ATC_RATE_P_MAX", 1.0),
    "MC_YAWRATE_MAX": ("ATC_RATE_Y_MAX", 1.0),
}


def ardupilot_value(px4_name: str, raw: float) -> float:
    """An ArduCopter parameter's value in the PX4 parameter's units."""
    name, scale = PX4_TO_ARDUPILOT[px4_name]
    if name.startswith("ATC_RATE_") and raw == 0.0:
        return _NO_LIMIT_DEG_S
    return raw * scale


def climb_rate(thrust: float, up_m_s: float, down_m_s: float) -> float:
    """GUIDED's reading of SET_ATTITUDE_TARGET thrust (0..1) as a climb rate: 0.5 holds altitude."""
    if thrust >= 0.5:
        return (thrust - 0.5) * 2.0 * up_m_s
    return (thrust - 0.5) * 2.0 * down_m_s
