"""COMMAND_LONG / COMMAND_INT handling of the emulated board: every command gets a COMMAND_ACK.

Results follow PX4's commander: a refused arm is DENIED, a refused mode change TEMPORARILY_REJECTED, an unknown
command UNSUPPORTED, a bad parameter DENIED.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from aet_rt.sim.flight_board.flight import FORCE_MAGIC, RefusalReason
from aet_rt.sim.flight_board.modes import BoardMode, Flavour
from aet_rt.sim.flight_board.telemetry import HOME_ALT_M
from protocols.mavlink import dialect

if TYPE_CHECKING:
    from aet_rt.sim.flight_board.autopilot import Autopilot

D: Any = dialect
ACCEPTED: int = D.MAV_RESULT_ACCEPTED
DENIED: int = D.MAV_RESULT_DENIED
UNSUPPORTED: int = D.MAV_RESULT_UNSUPPORTED
REJECTED: int = D.MAV_RESULT_TEMPORARILY_REJECTED
FAILED: int = D.MAV_RESULT_FAILED


@dataclass(frozen=True, slots=True)
class BoardCommand:
    """COMMAND_LONG and COMMAND_INT brought to one shape (params 5–7 as floats)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    source: tuple[int, int]

    @classmethod
    def from_message(cls, msg: Any) -> BoardCommand:
        if msg.get_type() == "COMMAND_INT":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        else:
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return cls(int(msg.command), tuple(float(v) for v in p), (msg.get_srcSystem(), msg.get_srcComponent()))  # type: ignore[arg-type]


Handler = Callable[["Autopilot", BoardCommand], int]


def _arm(ap: Autopilot, cmd: BoardCommand) -> int:
    now = ap.now()
    force = cmd.params[1] == FORCE_MAGIC
    if cmd.params[0] == 1.0:
        refusal = ap.core.arm(now, force)
    elif cmd.params[0] == 0.0:
        refusal = ap.core.disarm(now, force)
    else:
        return DENIED
    return _result(ap, refusal, DENIED)


def _set_mode(ap: Autopilot, cmd: BoardCommand) -> int:
    if not int(cmd.params[0]) & D.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return UNSUPPORTED  # PX4 ignores base-mode-only requests too
    mode = ap.modes.from_command(cmd.params[1], cmd.params[2])
    if mode is None:
        return _result(ap, RefusalReason.NO_MODE, DENIED)
    return _result(ap, ap.set_mode(mode), REJECTED)


def _takeoff(ap: Autopilot, cmd: BoardCommand) -> int:
    alt = cmd.params[6]  # PX4: AMSL; ArduCopter: above home
    altitude = None if math.isnan(alt) else alt - HOME_ALT_M if ap.config.flavour is Flavour.PX4 else alt
    return _result(ap, ap.core.takeoff(altitude, ap.now()), DENIED)


def _land(ap: Autopilot, cmd: BoardCommand) -> int:
    return _result(ap, ap.set_mode(BoardMode.LAND), REJECTED)


def _rtl(ap: Autopilot, cmd: BoardCommand) -> int:
    return _result(ap, ap.set_mode(BoardMode.RTL), REJECTED)


def _set_interval(ap: Autopilot, cmd: BoardCommand) -> int:
    return ACCEPTED if ap.streams.set_interval(int(cmd.params[0]), cmd.params[1]) else DENIED


def _get_interval(ap: Autopilot, cmd: BoardCommand) -> int:
    msgid = int(cmd.params[0])
    interval = ap.streams.interval_us(msgid)
    if interval is None:
        return DENIED
    ap.after_ack.append(D.MAVLink_message_interval_message(msgid, interval))
    return ACCEPTED


def _request_message(ap: Autopilot, cmd: BoardCommand) -> int:
    return ACCEPTED if ap.send_once(int(cmd.params[0])) else DENIED


def _request_named(msgid: int) -> Handler:
    return lambda ap, cmd: ACCEPTED if ap.send_once(msgid) else FAILED


def _result(ap: Autopilot, refusal: RefusalReason | None, code: int) -> int:
    if refusal is None:
        return ACCEPTED
    ap.refusals.append(refusal)
    return code


HANDLERS: dict[int, Handler] = {
    D.MAV_CMD_COMPONENT_ARM_DISARM: _arm,
    D.MAV_CMD_DO_SET_MODE: _set_mode,
    D.MAV_CMD_NAV_TAKEOFF: _takeoff,
    D.MAV_CMD_NAV_LAND: _land,
    D.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    D.MAV_CMD_SET_MESSAGE_INTERVAL: _set_interval,
    D.MAV_CMD_GET_MESSAGE_INTERVAL: _get_interval,
    D.MAV_CMD_REQUEST_MESSAGE: _request_message,
    D.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_named(D.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
    D.MAV_CMD_GET_HOME_POSITION: _request_named(D.MAVLINK_MSG_ID_HOME_POSITION),
}


def handle_command(ap: Autopilot, msg: Any) -> None:
    """Run a COMMAND_LONG/COMMAND_INT addressed to this board and acknowledge it."""
    cmd = BoardCommand.from_message(msg)
    handler = HANDLERS.get(cmd.command)
    try:
        result = UNSUPPORTED if handler is None else handler(ap, cmd)
    except (ValueError, OverflowError):  # NaN or ±inf where an integer belongs (a message id, a mode)
        result = DENIED
    ap.commands_seen.append((cmd.command, result))
    ap.send(D.MAVLink_command_ack_message(cmd.command, result, 0, 0, cmd.source[0], cmd.source[1]))
    for reply in ap.after_ack:  # ACK first, as clients wait for it before the reply (MAVSDK, mavutil scripts)
        ap.send(reply)
    ap.after_ack.clear()
