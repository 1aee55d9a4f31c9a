"""Flight modes of the emulated board and their HEARTBEAT ``custom_mode`` encodings (PX4 and ArduPilot Copter).

PX4 packs ``custom_mode`` as ``main_mode << 16 | sub_mode << 24`` (``px4_custom_mode.h``); DO_SET_MODE carries
the main mode in param2 and the sub mode in param3. ArduCopter's ``custom_mode`` is its mode number, param2.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Flavour(enum.Enum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class BoardMode(enum.Enum):
    """What the emulated board does; named after PX4's modes."""

    MANUAL = "MANUAL"
    STABILIZED = "STABILIZED"
    ALTCTL = "ALTCTL"
    POSCTL = "POSCTL"
    OFFBOARD = "OFFBOARD"
    HOLD = "AUTO.LOITER"
    TAKEOFF = "AUTO.TAKEOFF"
    LAND = "AUTO.LAND"
    RTL = "AUTO.RTL"


class Px4Main(enum.IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class Px4AutoSub(enum.IntEnum):
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


_PX4: dict[BoardMode, tuple[int, int]] = {
    BoardMode.MANUAL: (Px4Main.MANUAL, 0),
    BoardMode.STABILIZED: (Px4Main.STABILIZED, 0),
    BoardMode.ALTCTL: (Px4Main.ALTCTL, 0),
    BoardMode.POSCTL: (Px4Main.POSCTL, 0),
    BoardMode.OFFBOARD: (Px4Main.OFFBOARD, 0),
    BoardMode.HOLD: (Px4Main.AUTO, Px4AutoSub.LOITER),
    BoardMode.TAKEOFF: (Px4Main.AUTO, Px4AutoSub.TAKEOFF),
    BoardMode.LAND: (Px4Main.AUTO, Px4AutoSub.LAND),
    BoardMode.RTL: (Px4Main.AUTO, Px4AutoSub.RTL),
}

# ArduCopter mode numbers (ArduCopter/mode.h). GUIDED stands in for PX4 OFFBOARD; it also takes off.
_ARDU: dict[BoardMode, int] = {
    BoardMode.STABILIZED: 0,
    BoardMode.ALTCTL: 2,
    BoardMode.OFFBOARD: 4,
    BoardMode.HOLD: 5,
    BoardMode.RTL: 6,
    BoardMode.LAND: 9,
    BoardMode.POSCTL: 16,  # POSHOLD
    BoardMode.MANUAL: 1,  # ACRO: the closest ArduCopter has to PX4 MANUAL
}
_ARDU_ALIASES = {20: BoardMode.OFFBOARD}  # GUIDED_NOGPS
_ARDU_TAKEOFF = 4  # ArduCopter reports GUIDED while it climbs


@dataclass(frozen=True, slots=True)
class ModeTable:
    """Encode and decode one flavour's custom modes."""

    flavour: Flavour

    def custom_mode(self, mode: BoardMode) -> int:
        if self.flavour is Flavour.PX4:
            main, sub = _PX4[mode]
            return int(main) << 16 | int(sub) << 24
        return _ARDU_TAKEOFF if mode is BoardMode.TAKEOFF else _ARDU[mode]

    def from_command(self, param2: float, param3: float) -> BoardMode | None:
        """The mode a DO_SET_MODE asks for (None if the flavour has no such mode)."""
        if self.flavour is Flavour.PX4:
            main, sub = int(param2), int(param3)
            for mode, (m, s) in _PX4.items():
                if m == main and (s == sub or (main != Px4Main.AUTO and sub == 0)):
                    return mode
            if main == Px4Main.AUTO and sub == Px4AutoSub.READY:
                return BoardMode.HOLD
            return None
        return self.from_custom_mode(int(param2))

    def from_custom_mode(self, custom_mode: int) -> BoardMode | None:
        """The mode a SET_MODE message's custom_mode names."""
        if self.flavour is Flavour.PX4:
            return self.from_command(custom_mode >> 16 & 0xFF, custom_mode >> 24 & 0xFF)
        for mode, number in _ARDU.items():
            if number == custom_mode:
                return mode
        return _ARDU_ALIASES.get(custom_mode)
