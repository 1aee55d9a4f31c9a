"""Servo configuration at startup and the safe stop at shutdown (transactions of :class:`ServoBus`).

Configuration, per servo: PING (ABSENT if no answer), READ of the table head 0..49 (model number, speed unit
from phase bit 2, the registers to set), WRITE of only the registers that differ (return delay, status return
level, mode, acceleration, torque limit, goal speed 0 in speed mode or the angle limits of a single-turn position
servo, then torque enable), READ-back until they all agree. Position limits beyond one turn (a reel) are
enforced by the driver: it never commands a speed that drives further past them.
Each transaction is tried :attr:`Retries.attempts` times. EEPROM registers are written without unlocking
(Lock = 1): they take effect but do not persist, so the servos' flash is never worn by a start-up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from aet_rt.config.devices import ServoMode
from aet_rt.devices.sts_io import Expect, Miss, Outcome, Reply
from aet_rt.state import DeviceState
from aet_rt.transport import LinkClosed
from protocols.sts import encode_raw, ping, read, register, registers_in, sync_write, write
from protocols.sts.table import SPEED_UNIT_COARSE, SPEED_UNIT_FINE, decode_raw

if TYPE_CHECKING:
    from aet_rt.devices.servo_bus import ServoBus
    from aet_rt.devices.servo_model import ServoSlot

_HEAD = 50  # addresses 0..49: model … torque limit
_FACTORY_DELAY_S = 510e-6  # the largest return delay a servo can still have before we set it (register 7 = 255)
_PHASE_FINE_SPEED = 0x04
_HEAD_REGISTERS = registers_in(0, _HEAD)


@dataclass(frozen=True, slots=True)
class ServoSetup:
    """Outcome of configuring one servo."""

    name: str
    servo_id: int
    state: DeviceState
    model: int | None = None
    reason: str | None = None


async def configure_all(bus: ServoBus) -> tuple[ServoSetup, ...]:
    results = []
    for s in bus.slots:
        try:
            results.append(await configure_one(bus, s))
        except LinkClosed as exc:
            s.active = False
            s.health.lost(f"link lost: {exc.reason}")
            bus.health_tracker.lost(f"link lost: {exc.reason}")
            results.append(ServoSetup(s.spec.name, s.servo_id, DeviceState.FAILED, None, str(exc)))
    return tuple(results)


async def _transact(bus: ServoBus, s: ServoSlot, frame: bytes, length: int) -> Outcome:
    io = bus.io
    delay = _FACTORY_DELAY_S + bus.config.turnaround_us * 1e-6
    out: Outcome = Miss.MISSING
    for attempt in range(bus.retries.attempts):
        if attempt:
            s.health.count("retries")
        io.discard_pending()
        end = io.send(frame)
        (out,) = await io.collect([Expect(s.servo_id, length, delay)], end)
        if isinstance(out, Reply):
            return out
    return out


async def _read_head(bus: ServoBus, s: ServoSlot) -> dict[str, int] | None:
    out = await _transact(bus, s, read(s.servo_id, 0, _HEAD), _HEAD)
    if not isinstance(out, Reply):
        return None
    data = out.packet.data
    return {r.name: decode_raw(r, data[r.address : r.end]) for r in _HEAD_REGISTERS}


def desired_registers(bus: ServoBus, s: ServoSlot) -> dict[str, int]:
    """Raw values the servo must hold, in write order (torque enable last, after goal speed 0)."""
    spec = s.spec
    want = {
        "return_delay": spec.return_delay_register,
        "status_return_level": bus.status_return_level,
        "mode": 1 if spec.mode is ServoMode.SPEED else 0,
        "acceleration": spec.limits.acceleration_max_steps_s2 // 100,
        "torque_limit": spec.limits.torque_limit_permille,
    }
    if spec.mode is ServoMode.SPEED:
        want["goal_speed"] = 0
    elif spec.limits.position_min_steps >= 0 and spec.limits.position_max_steps <= 4095:
        # single-turn position mode: the servo enforces the limits itself (multi-turn ranges stay in software)
        want["min_angle_limit"] = spec.limits.position_min_steps
        want["max_angle_limit"] = spec.limits.position_max_steps
    want["torque_enable"] = 1 if spec.torque_enable else 0
    return want


async def probe(bus: ServoBus, s: ServoSlot) -> Outcome:
    """One PING, waiting as long as a servo still at factory settings takes to answer."""
    io = bus.io
    io.discard_pending()
    end = io.send(ping(s.servo_id))
    (out,) = await io.collect([Expect(s.servo_id, 0, _FACTORY_DELAY_S + bus.config.turnaround_us * 1e-6)], end)
    return out


async def configure_one(bus: ServoBus, s: ServoSlot) -> ServoSetup:
    """Configure one servo (see the module docstring); it joins the cycle only if everything took."""
    s.active = False
    s.probe = False
    name, sid = s.spec.name, s.servo_id
    if not isinstance(await _transact(bus, s, ping(sid), 0), Reply):
        s.health.absent("no answer to PING")
        s.probe = True  # it may be plugged in later
        return ServoSetup(name, sid, DeviceState.ABSENT, None, "no answer to PING")
    head = await _read_head(bus, s)
    if head is None:
        return _failed(s, "no answer to READ of the control table", None)
    model = head["servo_major"] | head["servo_minor"] << 8
    if bus.expected_model is not None and model != bus.expected_model:
        return _failed(s, f"model number {model}, expected {bus.expected_model}", model)
    s.speed_unit = SPEED_UNIT_FINE if head["phase"] & _PHASE_FINE_SPEED else SPEED_UNIT_COARSE
    want = desired_registers(bus, s)
    for _ in range(bus.retries.attempts):
        wrong = [n for n, v in want.items() if head[n] != v]
        if not wrong:
            s.active = True
            s.health.good(bus.clock.now())
            return ServoSetup(name, sid, DeviceState.OK, model)
        acked = head["status_return_level"] == 1 or want["status_return_level"] == 1
        for reg_name in wrong:
            await _write(bus, s, reg_name, want[reg_name], acked)
        again = await _read_head(bus, s)
        if again is None:
            return _failed(s, "no answer to the read-back", model)
        head = again
    wrong_text = ", ".join(f"{n}={head[n]} (want {want[n]})" for n in want if head[n] != want[n])
    return _failed(s, f"registers did not take: {wrong_text}", model)


async def _write(bus: ServoBus, s: ServoSlot, reg_name: str, raw: int, acked: bool) -> None:
    reg = register(reg_name)
    frame = write(s.servo_id, reg.address, encode_raw(reg, raw))
    if acked:  # the ack only saves time; the read-back decides
        await _transact(bus, s, frame, 0)
    else:
        bus.io.discard_pending()
        bus.io.send(frame)


def _failed(s: ServoSlot, reason: str, model: int | None) -> ServoSetup:
    s.health.fail(reason)
    return ServoSetup(s.spec.name, s.servo_id, DeviceState.FAILED, model, reason)


async def safe_stop_all(bus: ServoBus, torque_off: bool) -> bool:
    """Broadcast goal speed 0 (twice: there is no ack), torque off if asked, then read back each active servo."""
    ids = [s.servo_id for s in bus.slots]
    speed, torque = register("goal_speed"), register("torque_enable")
    frames = [sync_write(speed.address, speed.size, {i: encode_raw(speed, 0) for i in ids})]
    if torque_off:
        frames.append(sync_write(torque.address, torque.size, {i: encode_raw(torque, 0) for i in ids}))
    try:
        for frame in frames:
            bus.io.discard_pending()
            bus.io.send(frame)
            bus.io.send(frame)
        ok = True
        span = speed.end - torque.address
        for s in bus.slots:
            if not s.active:
                continue
            out = await _transact(bus, s, read(s.servo_id, torque.address, span), span)
            if not isinstance(out, Reply):
                ok = False
                continue
            data = out.packet.data
            stopped = decode_raw(speed, data[speed.address - torque.address :]) == 0
            ok = ok and stopped and (not torque_off or data[0] == 0)
        return ok
    except LinkClosed as exc:
        bus.health_tracker.lost(f"link lost during safe stop: {exc.reason}")
        return False
