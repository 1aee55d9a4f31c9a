"""Fault injection for ``aet-hil``: one command vocabulary for the config's ``hil.faults`` and the control port.

A command is a JSON object with a ``fault`` key; :meth:`FaultController.handle` validates it completely before
it changes anything and answers ``{"ok": true, ...}`` or ``{"ok": false, "error": reason}``::

    {"fault": "servo_overload", "id": 3}               overload bit set (latched until the host re-enables torque)
    {"fault": "servo_unplug", "id": 3} / servo_replug   that servo answers nothing
    {"fault": "imu_unplug", "disk": 2} / imu_replug     that IMU sends nothing
    {"fault": "imu_stuck", "disk": 2, "on": true}       frozen outputs
    {"fault": "link_loss", "device": "flight_board", "seconds": 2}   omit seconds: until link_restore / clear
    {"fault": "link_restore", "device": "servo_bus"}
    {"fault": "bit_error_rate", "device": "servo_bus", "rate": 1e-4}  omit device: every pty link
    {"fault": "drop_replies", "id": 1, "probability": 0.2}  omit id: every servo; device flight_board|odometry:
                                                        that fraction of MAVLink frames
    {"fault": "late_replies", "id": 1, "probability": 0.2, "seconds": 0.002}
    {"fault": "corrupt_replies", "id": 1, "probability": 0.1}
    {"fault": "latency", "device": "odometry", "seconds": 0.03}   every MAVLink frame of that link
    {"fault": "heartbeat_loss", "on": true}             the flight board stops its HEARTBEATs
    {"fault": "clear"}                                  every injected fault off
    {"fault": "status"}                                 no change: the faults in force and the counters
"""

from __future__ import annotations

import asyncio
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from aet_rt.config.sim import FaultInjection
from aet_rt.control.jsonline import JsonLineError, loads_line
from aet_rt.hil.serve import HilRig
from aet_rt.sim.servo_bus.motor import ServoFault

Probability = Annotated[float, Field(ge=0.0, le=1.0)]
MAVLINK_LINKS = ("flight_board", "odometry")


class FaultError(ValueError):
    """A command refused: nothing was changed."""


class _Command(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ServoCmd(_Command):
    fault: Literal["servo_overload", "servo_unplug", "servo_replug"]
    id: int = Field(ge=0, le=253)


class ImuCmd(_Command):
    fault: Literal["imu_unplug", "imu_replug"]
    disk: int = Field(ge=1, le=8)


class ImuStuckCmd(_Command):
    fault: Literal["imu_stuck"]
    disk: int = Field(ge=1, le=8)
    on: bool = True


class LinkLossCmd(_Command):
    fault: Literal["link_loss"]
    device: str
    seconds: float | None = Field(default=None, gt=0.0, le=86400.0)


class LinkRestoreCmd(_Command):
    fault: Literal["link_restore"]
    device: str


class BitErrorCmd(_Command):
    fault: Literal["bit_error_rate"]
    device: str | None = None
    rate: float = Field(ge=0.0, le=0.01)


class ReplyCmd(_Command):
    fault: Literal["drop_replies", "late_replies", "corrupt_replies"]
    id: int | None = Field(default=None, ge=0, le=253)
    device: str | None = None
    probability: Probability
    seconds: float = Field(default=0.001, ge=0.0, le=1.0)


class LatencyCmd(_Command):
    fault: Literal["latency"]
    device: Literal["flight_board", "odometry"]
    seconds: float = Field(ge=0.0, le=10.0)


class HeartbeatCmd(_Command):
    fault: Literal["heartbeat_loss"]
    on: bool = True


class PlainCmd(_Command):
    fault: Literal["clear", "status"]


Command = Annotated[
    ServoCmd | ImuCmd | ImuStuckCmd | LinkLossCmd | LinkRestoreCmd | BitErrorCmd | ReplyCmd | LatencyCmd
    | HeartbeatCmd | PlainCmd,
    Field(discriminator="fault"),
]
_COMMAND: TypeAdapter[Command] = TypeAdapter(Command)


def parse_command(raw: object) -> Command:
    """A validated command from decoded JSON; :class:`FaultError` with a one-line reason otherwise."""
    if not isinstance(raw, dict):
        raise FaultError(f"a command is a JSON object with a 'fault' key, not {type(raw).__name__}")
    try:
        return _COMMAND.validate_python(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise FaultError(f"{where}: {first['msg']}" if where else str(first["msg"])) from None


class FaultController:
    """Applies commands to a running :class:`HilRig` (see the module docstring)."""

    def __init__(self, rig: HilRig) -> None:
        self.rig = rig
        self._restores: dict[str, asyncio.TimerHandle] = {}

    # -- entry points -------------------------------------------------------------------------------------------
    def handle_line(self, line: str | bytes) -> dict[str, Any]:
        """One JSON line in, one reply object out; never raises for bad input."""
        return self.answer_line(line)[0]

    def answer_line(self, line: str | bytes) -> tuple[dict[str, Any], bool]:
        """:meth:`handle_line`'s reply, and whether the line was a command at all: a well-formed command refused
        by the rig (no such servo) is one; a line that is not JSON or not a command is not."""
        try:
            raw = loads_line(line)
        except JsonLineError as exc:
            return {"ok": False, "error": str(exc)}, False
        try:
            cmd = parse_command(raw)
        except FaultError as exc:
            return {"ok": False, "error": str(exc)}, False
        try:
            detail = self.apply(cmd)
        except FaultError as exc:
            return {"ok": False, "error": str(exc)}, True
        return {"ok": True, "fault": cmd.fault, **detail}, True

    def handle(self, raw: object) -> dict[str, Any]:
        try:
            cmd = parse_command(raw)
            detail = self.apply(cmd)
        except FaultError as exc:
            return {"ok": False, "error": str(exc)}
        return {"ok": True, "fault": cmd.fault, **detail}

    def apply_config(self, faults: FaultInjection) -> None:
        """The config's ``hil.faults`` at start-up, through the same commands."""
        self.apply(BitErrorCmd(fault="bit_error_rate", rate=faults.bit_error_rate))
        self.apply(ReplyCmd(fault="drop_replies", probability=faults.dropped_reply_rate))
        self.apply(ReplyCmd(fault="late_replies", probability=faults.late_reply_rate, seconds=faults.late_reply_s))
        for servo_id in faults.overloaded_servos:
            self.apply(ServoCmd(fault="servo_overload", id=servo_id))
        for disk in faults.unplugged_imus:
            self.apply(ImuCmd(fault="imu_unplug", disk=disk))
        loop = asyncio.get_running_loop()
        for outage in faults.link_outages:
            self._device(outage.device)
            cmd = LinkLossCmd(fault="link_loss", device=outage.device, seconds=outage.duration_s)
            loop.call_later(outage.at_s, self.apply, cmd)

    # -- dispatch -------------------------------------------------------------------------------------------------
    def apply(self, cmd: Command) -> dict[str, Any]:
        match cmd:
            case ServoCmd():
                return self._servo(cmd)
            case ImuCmd() | ImuStuckCmd():
                return self._imu(cmd)
            case LinkLossCmd():
                return self._link_loss(cmd.device, cmd.seconds)
            case LinkRestoreCmd():
                self._device(cmd.device)
                self._restore(cmd.device)
                return {"device": cmd.device}
            case BitErrorCmd():
                return self._bit_errors(cmd)
            case ReplyCmd():
                return self._replies(cmd)
            case LatencyCmd():
                self._latency(cmd.device, cmd.seconds)
                return {"device": cmd.device, "seconds": cmd.seconds}
            case HeartbeatCmd():
                self._board().faults.heartbeats_stopped = cmd.on
                return {"on": cmd.on}
            case PlainCmd(fault="clear"):
                self.clear()
                return {}
            case _:
                return self.status()

    # -- handlers -------------------------------------------------------------------------------------------------
    def _servo(self, cmd: ServoCmd) -> dict[str, Any]:
        servo = self.rig.servos.get(cmd.id)
        if servo is None:
            raise FaultError(f"no servo with id {cmd.id} on the bus (ids: {sorted(self.rig.servos)})")
        if cmd.fault == "servo_overload":
            servo.force_overload()
        else:
            servo.faults.unplugged = cmd.fault == "servo_unplug"
        return {"id": cmd.id}

    def _imu(self, cmd: ImuCmd | ImuStuckCmd) -> dict[str, Any]:
        device = self.rig.imus.get(cmd.disk)
        if device is None:
            raise FaultError(f"no IMU served on end disk {cmd.disk} (disks: {sorted(self.rig.imus)})")
        if isinstance(cmd, ImuStuckCmd):
            device.faults.stuck = cmd.on
        else:
            device.faults.unplugged = cmd.fault == "imu_unplug"
        return {"disk": cmd.disk}

    def _device(self, device: str) -> str:
        if device not in self.rig.wires:
            raise FaultError(f"unknown device {device!r} (served: {', '.join(self.rig.wires)})")
        return device

    def _link_loss(self, device: str, seconds: float | None) -> dict[str, Any]:
        wire = self.rig.wires[self._device(device)]
        self._cancel_restore(device)
        wire.lost = True  # that link only: the board's other link (gcs) keeps talking, as TELEM2 would
        if seconds is not None:
            self._restores[device] = asyncio.get_running_loop().call_later(seconds, self._restore, device)
        return {"device": device, "seconds": seconds}

    def _restore(self, device: str) -> None:
        self._cancel_restore(device)
        self.rig.wires[device].lost = False

    def _cancel_restore(self, device: str) -> None:
        handle = self._restores.pop(device, None)
        if handle is not None:
            handle.cancel()

    def _bit_errors(self, cmd: BitErrorCmd) -> dict[str, Any]:
        if cmd.device is not None:
            names = [self._device(cmd.device)]
        else:
            names = [n for n in self.rig.wires if n not in MAVLINK_LINKS]
        for name in names:
            self.rig.wires[name].bit_error_rate = cmd.rate
        return {"devices": names, "rate": cmd.rate}

    def _replies(self, cmd: ReplyCmd) -> dict[str, Any]:
        if cmd.device is not None and cmd.device != "servo_bus":
            if cmd.fault != "drop_replies" or cmd.device not in MAVLINK_LINKS or cmd.id is not None:
                raise FaultError(f"{cmd.fault} on {cmd.device!r}: only drop_replies, without id, on {MAVLINK_LINKS}")
            self._drop_frames(cmd.device, cmd.probability)
            return {"device": cmd.device, "probability": cmd.probability}
        if cmd.id is not None and cmd.id not in self.rig.servos:
            raise FaultError(f"no servo with id {cmd.id} on the bus (ids: {sorted(self.rig.servos)})")
        ids = [cmd.id] if cmd.id is not None else sorted(self.rig.servos)
        for servo_id in ids:
            f = self.rig.servos[servo_id].faults
            if cmd.fault == "drop_replies":
                f.drop_reply_probability = cmd.probability
            elif cmd.fault == "late_replies":
                f.late_reply_probability, f.late_reply_s = cmd.probability, cmd.seconds
            else:
                f.corrupt_reply_probability = cmd.probability
        return {"ids": ids, "probability": cmd.probability}

    def _board(self) -> Any:
        if self.rig.board is None:
            raise FaultError("no flight board served")
        return self.rig.board

    def _drop_frames(self, device: str, fraction: float) -> None:
        target = self._board() if device == "flight_board" else self.rig.odometry
        if target is None:
            raise FaultError(f"no {device} served")
        target.faults.drop_fraction = fraction

    def _latency(self, device: str, seconds: float) -> None:
        if device == "flight_board":
            self._board().faults.delay_s = seconds
        elif self.rig.odometry is not None:
            self.rig.odometry.latency_s = seconds

    def clear(self) -> None:
        for device in list(self.rig.wires):
            self._restore(device)
            self.rig.wires[device].bit_error_rate = 0.0
        for servo in self.rig.servos.values():
            f = servo.faults
            f.drop_reply_probability = f.late_reply_probability = f.corrupt_reply_probability = 0.0
            f.unplugged = False
        for imu in self.rig.imus.values():
            imu.faults.unplugged = imu.faults.stuck = False
            imu.faults.bit_error_rate = 0.0
        if self.rig.board is not None:
            bf = self.rig.board.faults
            bf.heartbeats_stopped, bf.drop_fraction, bf.delay_s = False, 0.0, 0.0
        if self.rig.odometry is not None:
            self.rig.odometry.faults.drop_fraction = 0.0
            self.rig.odometry.latency_s = 0.0

    def status(self) -> dict[str, Any]:
        rig = self.rig
        servos = {
            str(i): {"unplugged": s.faults.unplugged, "overload": bool(s.motor.state.faults & ServoFault.OVERLOAD),
                     "drop": s.faults.drop_reply_probability, "late": s.faults.late_reply_probability,
                     "corrupt": s.faults.corrupt_reply_probability}
            for i, s in rig.servos.items()
        }  # fmt: skip
        imus = {str(d): {"unplugged": dev.faults.unplugged, "stuck": dev.faults.stuck} for d, dev in rig.imus.items()}
        links = {
            name: {"lost": w.lost, "bit_error_rate": w.bit_error_rate, **w.wire.as_dict()}
            for name, w in rig.wires.items()
        }
        return {"servos": servos, "imus": imus, "links": links, "sim_time_s": rig.world.time_s}
