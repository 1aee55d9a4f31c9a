"""The emulated board's parameters: a realistic PX4 multicopter subset, typed, with ranges.

PX4 sends integer parameters bytewise (the int32's bytes in PARAM_VALUE's float field,
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot casts them to float. ``wire_value`` / ``from_wire``
do that encoding for the flavour in use.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

from aet_rt.sim.flight_board.modes import Flavour


class BoardParamType(enum.IntEnum):
    """MAV_PARAM_TYPE values used here."""

    INT32 = 6
    REAL32 = 9


@dataclass(frozen=True, slots=True)
class ParamSpec:
    name: str
    type: BoardParamType
    default: float
    minimum: float
    maximum: float


def _f(name: str, default: float, lo: float, hi: float) -> ParamSpec:
    return ParamSpec(name, BoardParamType.REAL32, default, lo, hi)


def _i(name: str, default: int, lo: int, hi: int) -> ParamSpec:
    return ParamSpec(name, BoardParamType.INT32, float(default), float(lo), float(hi))


# Defaults and ranges from the PX4 parameter reference (v1.14), multicopter.
PX4_PARAMS: tuple[ParamSpec, ...] = (
    _f("COM_OF_LOSS_T", 1.0, 0.0, 60.0),
    _i("COM_OBL_RC_ACT", 0, 0, 7),
    _f("COM_DISARM_LAND", 2.0, -1.0, 20.0),
    _f("COM_DISARM_PRFLT", 10.0, -1.0, 20.0),
    _i("COM_RC_IN_MODE", 4, 0, 4),
    _i("COM_ARM_WO_GPS", 1, 0, 1),
    _i("NAV_RCL_ACT", 2, 0, 6),
    _i("NAV_DLL_ACT", 0, 0, 6),
    _f("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0),
    _f("MPC_XY_P", 0.95, 0.0, 2.0),
    _f("MPC_Z_P", 1.0, 0.0, 1.5),
    _f("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5.0),
    _f("MPC_Z_VEL_P_ACC", 4.0, 2.0, 15.0),
    _f("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0),
    _f("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0),
    _f("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0),
    _f("MPC_LAND_SPEED", 0.7, 0.6, 10.0),
    _f("MPC_TKO_SPEED", 1.5, 1.0, 5.0),
    _f("MPC_THR_HOVER", 0.5, 0.1, 0.8),
    _f("MPC_THR_MIN", 0.12, 0.05, 1.0),
    _f("MPC_TILTMAX_AIR", 45.0, 20.0, 89.0),
    _f("MC_ROLL_P", 6.5, 0.0, 12.0),
    _f("MC_PITCH_P", 6.5, 0.0, 12.0),
    _f("MC_YAW_P", 2.8, 0.0, 5.0),
    _f("MC_ROLLRATE_P", 0.15, 0.01, 0.5),
    _f("MC_ROLLRATE_I", 0.2, 0.0, 10.0),
    _f("MC_ROLLRATE_D", 0.003, 0.0, 0.01),
    _f("MC_PITCHRATE_P", 0.15, 0.01, 0.6),
    _f("MC_PITCHRATE_I", 0.2, 0.0, 10.0),
    _f("MC_PITCHRATE_D", 0.003, 0.0, 0.01),
    _f("MC_YAWRATE_P", 0.2, 0.0, 0.6),
    _f("MC_YAWRATE_I", 0.1, 0.0, 10.0),
    _f("MC_ROLLRATE_MAX", 220.0, 0.0, 1800.0),
    _f("MC_PITCHRATE_MAX", 220.0, 0.0, 1800.0),
    _f("MC_YAWRATE_MAX", 200.0, 0.0, 1800.0),
    _i("SYS_AUTOSTART", 4001, 0, 9999999),
    _i("MAV_SYS_ID", 1, 1, 250),
    _i("BAT1_N_CELLS", 4, 1, 16),
)


class ParamError(ValueError):
    """A PARAM_SET the board refuses (unknown name, wrong type, out of range, not finite)."""


class ParamStore:
    """Current values by name and index (index = position in the table, stable)."""

    def __init__(self, specs: tuple[ParamSpec, ...] = PX4_PARAMS, flavour: Flavour = Flavour.PX4) -> None:
        self._specs = specs
        self._index = {s.name: i for i, s in enumerate(specs)}
        self._values = [s.default for s in specs]
        self._flavour = flavour

    def __len__(self) -> int:
        return len(self._specs)

    def __getitem__(self, name: str) -> float:
        return self._values[self._index[name]]

    def index_of(self, name: str) -> int | None:
        return self._index.get(name)

    def spec(self, index: int) -> ParamSpec:
        return self._specs[index]

    def value(self, index: int) -> float:
        return self._values[index]

    def set(self, name: str, value: float, param_type: int) -> int:
        """Set from a decoded wire value; returns the index. Raises ParamError and changes nothing."""
        index = self._index.get(name)
        if index is None:
            raise ParamError(f"{name}: no such parameter")
        spec = self._specs[index]
        if param_type != spec.type:
            raise ParamError(f"{name}: type {param_type} sent, the parameter is {spec.type.name}")
        if not math.isfinite(value) or not spec.minimum <= value <= spec.maximum:
            raise ParamError(f"{name}: {value} outside [{spec.minimum}, {spec.maximum}]")
        self._values[index] = float(int(value)) if spec.type is BoardParamType.INT32 else value
        return index

    def wire_value(self, index: int) -> float:
        """The float PARAM_VALUE carries for this parameter."""
        spec, value = self._specs[index], self._values[index]
        if spec.type is BoardParamType.INT32 and self._flavour is Flavour.PX4:
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return float(struct.unpack("<f", struct.pack("<f", value))[0])

    def from_wire(self, value: float, param_type: int) -> float:
        """Decode PARAM_SET's float field for a parameter of ``param_type``."""
        if param_type == BoardParamType.INT32 and self._flavour is Flavour.PX4:
            return float(struct.unpack("<i", struct.pack("<f", value))[0])
        return float(value)
