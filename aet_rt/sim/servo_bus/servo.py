"""One emulated STS3032: its firmware's instruction handling over :class:`ServoMemory`, driving a ServoMotor.

The firmware view: host writes land in the memory table and the registers the motor obeys are pushed to the
:class:`ServoMotor` (which the World steps with the tendon load); present values are pulled from the motor each
time they are read. Replies are whole status frames; *when* they go out is the bus's business
(:mod:`aet_rt.sim.servo_bus.emulator`).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np

from aet_rt.sim.servo_bus.memory import ServoMemory, plain_write
from aet_rt.sim.servo_bus.motor import MotorMode, ServoFault, ServoMotor
from protocols.sts.packets import (
    BROADCAST_ID,
    Instruction,
    InstructionPacket,
    ServoError,
    StatusPacket,
    encode_status,
)
from protocols.sts.table import BAUD_RATES, BY_NAME, SPEED_UNIT_COARSE, SPEED_UNIT_FINE, ServoRegister

# Where the present values live in the control table: a read computes only the values it covers
# (present_span); the driver's 500 Hz read of the first five is packed at once (STATUS_*).
PRESENT = ("present_position", "present_speed", "present_load", "present_voltage", "present_temperature",
           "servo_status", "moving", "current_goal_position", "present_current")  # fmt: skip
# (value index in PRESENT, address, size, sign bit, raw min, raw max) per register a read covers
Layout = tuple[int, int, int, int | None, int, int]
PRESENT_SPANS: dict[tuple[int, int], tuple[Layout, ...]] = {}


def _status_block() -> tuple[int, int, struct.Struct]:
    """The read the driver makes at 500 Hz — present position, speed, load, voltage, temperature, back to back — as
    address, length and the struct that packs their words (what :meth:`ServoEmulator._pull_status_block` does)."""
    regs = [BY_NAME[n] for n in PRESENT[:5]]
    if any(a.end != b.address for a, b in pairwise(regs)) or any(r.size > 2 for r in regs):
        raise ValueError("the present-value block is not five contiguous registers")
    if [r.sign_bit is not None for r in regs] != [True, True, True, False, False]:
        raise ValueError("the present-value block's signs are not where _pull_status_block puts them")
    pack = struct.Struct("<" + "".join("H" if r.size == 2 else "B" for r in regs))
    return regs[0].address, regs[-1].end - regs[0].address, pack


def _limits(name: str) -> tuple[int, int, int]:
    """Raw min, raw max and sign bit (0 if unsigned) of a register."""
    reg = BY_NAME[name]
    return reg.raw_min, reg.raw_max, reg.sign_bit or 0


def present_span(address: int, length: int) -> tuple[Layout, ...]:
    """The present-value registers a read of ``length`` bytes at ``address`` covers, with the index of each one's
    value in PRESENT (cached per span; empty if it covers none)."""
    key = (address, length)
    found = PRESENT_SPANS.get(key)
    if found is None:
        hit = [k for k, n in enumerate(PRESENT) if BY_NAME[n].address < address + length and BY_NAME[n].end > address]
        found = PRESENT_SPANS[key] = tuple((k, r.address, r.size, r.sign_bit, r.raw_min, r.raw_max) for k, r in
                                            ((k, BY_NAME[PRESENT[k]]) for k in hit))  # fmt: skip
    return found


STATUS_ADDRESS, STATUS_LENGTH, STATUS_PACK = _status_block()
STATUS_LIMITS = tuple(_limits(n) for n in PRESENT[:5])  # (raw min, raw max, sign bit) of each, in order

RESTART_OFFLINE_S = 1.8


def _byte_register(name: str) -> int:
    reg = BY_NAME[name]
    if reg.size != 1 or reg.sign_bit is not None:
        raise ValueError(f"{name} is not a single unsigned byte")  # the properties below read it as one
    return reg.address


_ERRORS = [ServoError(bits) for bits in range(0x80)]
# (id, error bits, data length) → (status frame without data and checksum, sum of its checksummed bytes)
_STATUS_HEADS: dict[tuple[int, int, int], tuple[bytes, int]] = {}
_ID, _BAUD, _RETURN_DELAY, _PHASE = (_byte_register(n) for n in ("id", "baud_rate", "return_delay", "phase"))
STEPS_PER_TURN = 4096


def _signed_word_register(name: str) -> tuple[int, int]:
    reg = BY_NAME[name]
    if reg.size != 2 or reg.sign_bit is None:
        raise ValueError(f"{name} is not a sign-magnitude word")  # _pull_present and _apply decode it as one
    return reg.address, reg.sign_bit


_OFFSET_ADDRESS, _OFFSET_SIGN = _signed_word_register("offset")
_GOAL_SPEED_ADDRESS, _GOAL_SPEED_SIGN = _signed_word_register("goal_speed")
if plain_write(_GOAL_SPEED_ADDRESS, 2) != (BY_NAME["goal_speed"],):  # what sync_write's fast path relies on
    raise ValueError("a goal speed write is not one plain RAM register")
_STATUS_END = STATUS_ADDRESS + STATUS_LENGTH
# baud register code → bit/s (0 off the table): one index per bus packet instead of a length check
_BAUD_BY_CODE = tuple(BAUD_RATES[c] if c < len(BAUD_RATES) else 0 for c in range(256))
# module constants for _pull_status_block: (raw min, raw max, sign bit) of position, speed, load, voltage, temperature
(_POS_LO, _POS_HI, _POS_BIT), (_SPD_LO, _SPD_HI, _SPD_BIT), (_LOAD_LO, _LOAD_HI, _LOAD_BIT), (_VOLT_LO, _VOLT_HI, _), \
    (_TEMP_LO, _TEMP_HI, _) = STATUS_LIMITS  # fmt: skip


@dataclass(slots=True)
class ServoFaults:
    """Fault-injection knobs of one servo (mutable while running)."""

    drop_reply_probability: float = 0.0
    late_reply_probability: float = 0.0
    late_reply_s: float = 0.0
    corrupt_reply_probability: float = 0.0
    unplugged: bool = False


class ServoEmulator:
    """The firmware of one servo on the bus. ``handle`` returns the reply frame (or None) for one instruction."""

    def __init__(
        self,
        motor: ServoMotor,
        memory: ServoMemory | None = None,
        *,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.motor = motor
        self.memory = memory or ServoMemory()
        self.faults = ServoFaults()
        self.rng = rng or np.random.default_rng(0)
        self.offline_until = -1.0
        self._turn_offset = 0  # whole turns removed by RESET_TURNS (not a register)
        self._pending: tuple[int, bytes] | None = None
        self.counters = {"instructions": 0, "replies": 0, "dropped": 0, "corrupted": 0, "late": 0}
        self._hold_position()

    # -- identity and link facts -------------------------------------------------------------------------------
    # Single unsigned bytes, read straight from live memory: the bus asks for them several times per packet.
    @property
    def servo_id(self) -> int:
        return self.memory.live[_ID]

    @property
    def baud(self) -> int:
        return _BAUD_BY_CODE[self.memory.live[_BAUD]]

    @property
    def return_delay_s(self) -> float:
        return self.memory.live[_RETURN_DELAY] * 2e-6

    @property
    def speed_unit(self) -> float:
        return SPEED_UNIT_FINE if self.memory.live[_PHASE] & 0x04 else SPEED_UNIT_COARSE

    def online(self, now: float) -> bool:
        return not self.faults.unplugged and now >= self.offline_until

    def force_overload(self) -> None:
        """Fault knob: the overload protection trips now (torque off, ERR 0x20 until torque is re-enabled)."""
        self.motor.state.faults |= ServoFault.OVERLOAD

    # -- instructions ------------------------------------------------------------------------------------------
    def handle(self, packet: InstructionPacket, now: float) -> bytes | None:
        """Act on an instruction addressed to this servo (or broadcast); the reply frame if one is due."""
        if not self.online(now):
            return None
        self.counters["instructions"] += 1
        inst, p = packet.instruction, packet.params
        data: bytes | None = b""
        if inst is Instruction.PING:
            pass
        elif inst is Instruction.READ:
            data = self.read(p[0], p[1]) if len(p) == 2 else None
        elif inst is Instruction.WRITE:
            data = self._write(p[0], p[1:]) if len(p) >= 2 else None
        elif inst is Instruction.REG_WRITE:
            data = self._reg_write(p) if len(p) >= 2 else None
        elif inst is Instruction.ACTION:
            self.action()
        elif inst is Instruction.RECOVERY:
            self.memory.recover_factory()
            self._push_all()
        elif inst is Instruction.RESTART:
            self.restart(now)
            return None
        elif inst is Instruction.BACKUP:
            self.memory.persist_eeprom()
        elif inst is Instruction.RESET_TURNS:
            self._reset_turns()
        elif inst is Instruction.OFFSET_CAL:
            data = self._offset_cal(int.from_bytes(p[:2], "little")) if len(p) == 2 else None
        else:
            return None  # SYNC_* are split up by the bus
        if data is None:
            return None  # malformed parameters: the firmware ignores the packet
        return self._reply(packet, data)

    def sync_write(self, address: int, data: bytes) -> None:
        """This servo's slice of a SYNC_WRITE."""
        if address == _GOAL_SPEED_ADDRESS and len(data) == 2:  # the 500 Hz goal speed: what _write does, directly
            self.memory.live[address : address + 2] = data  # memory.write of a plain RAM register
            self._apply_goal_speed()
            return
        self._write(address, data)

    def sync_read(self, address: int, length: int, now: float) -> bytes | None:
        """This servo's reply to a SYNC_READ (always answered, whatever the status return level)."""
        if self.faults.unplugged or now < self.offline_until:  # online(now), tested here: six servos at 500 Hz
            return None
        self.counters["instructions"] += 1
        if address == STATUS_ADDRESS and length == STATUS_LENGTH:  # the driver's 500 Hz read
            return self._status(self._pull_status_block())  # the bytes memory.read would return
        self._pull_present(address, length)
        return self._status(self.memory.read(address, length))

    def read(self, address: int, length: int) -> bytes:
        self._pull_present(address, length)
        return self.memory.read(address, length)

    def action(self) -> None:
        if self._pending is not None:
            address, data = self._pending
            self._pending = None
            self.memory.set("async_write_flag", 0)
            self._write(address, data)

    def restart(self, now: float) -> None:
        """Offline for ~1.8 s, then back with RAM at power-on values (unsaved EEPROM writes are lost)."""
        self.offline_until = now + RESTART_OFFLINE_S
        self._pending = None
        self.memory.power_on()
        self.motor.state.faults = ServoFault.NONE
        self._hold_position()

    # -- replies -----------------------------------------------------------------------------------------------
    def _reply(self, packet: InstructionPacket, data: bytes) -> bytes | None:
        if packet.servo_id == BROADCAST_ID and packet.instruction is not Instruction.PING:
            return None
        level = self.memory.get("status_return_level")
        if level == 0 and packet.instruction not in (Instruction.PING, Instruction.READ):
            return None
        return self._status(data)

    def _status(self, data: bytes) -> bytes:
        bits = int(self.motor.state.faults) & 0x7F
        self.counters["replies"] += 1
        key = (self.memory.live[_ID], bits, len(data))
        head = _STATUS_HEADS.get(key)
        if head is None:  # encode_status checks the id, error and length once per combination
            frame = encode_status(StatusPacket(key[0], _ERRORS[bits], bytes(len(data))))
            head = _STATUS_HEADS[key] = (frame[:5], sum(frame[2:5]))  # FF FF, id, length, error
        # the frame encode_status makes, its checksum (protocols.sts.packets.checksum) over the cached sum
        return head[0] + data + bytes(((~(head[1] + sum(data))) & 0xFF,))

    # -- memory ↔ motor ----------------------------------------------------------------------------------------
    def _write(self, address: int, data: bytes) -> bytes:
        for reg in self.memory.write(address, data):
            self._apply(reg)
        return b""

    def _reg_write(self, params: bytes) -> bytes:
        self._pending = (params[0], bytes(params[1:]))
        self.memory.set("async_write_flag", 1)
        return b""

    def _apply(self, reg: ServoRegister) -> None:
        name, m = reg.name, self.motor
        if name == "goal_speed":
            self._apply_goal_speed()
        elif name == "torque_enable":
            value = self.memory.get(name)
            if value == 128:
                self._recentre(2048)
                self.memory.set(name, m.regs.torque_enable)
            else:
                m.set_torque_enable(value)
        elif name in ("goal_position", "min_angle_limit", "max_angle_limit", "offset"):
            self._push_goal()
        else:
            self._push_all()

    def _apply_goal_speed(self) -> None:
        """The 500 Hz cycle's own write: only this register moves (memory ≡ motor regs)."""
        live = self.memory.live
        word = live[_GOAL_SPEED_ADDRESS] | live[_GOAL_SPEED_ADDRESS + 1] << 8  # the word memory.get reads
        if word >> _GOAL_SPEED_SIGN & 1:
            word = -(word & ~(1 << _GOAL_SPEED_SIGN))
        self.motor.regs.goal_speed = round(word * (SPEED_UNIT_FINE if live[_PHASE] & 0x04 else SPEED_UNIT_COARSE))

    def _hold_position(self) -> None:
        """Power-on: the goal is where the shaft is, so enabling torque does not make it jump."""
        self._turn_offset = 0
        present = round(self.motor.state.position_steps) - self._frame_offset
        self.memory.set("goal_position", present)
        self._push_all()

    def _push_all(self) -> None:
        mem, r = self.memory, self.motor.regs
        r.mode = MotorMode(mem.get("mode"))
        r.torque_enable = mem.get("torque_enable")
        r.acceleration = mem.get("acceleration")
        r.goal_speed = round(mem.get("goal_speed") * self.speed_unit)
        r.torque_limit = mem.get("torque_limit")
        r.max_temperature_c = mem.get("max_temperature")
        r.min_voltage_dv = mem.get("min_voltage")
        r.max_voltage_dv = mem.get("max_voltage")
        r.overload_torque_pct = mem.get("overload_torque")
        r.protection_time_10ms = mem.get("protection_time")
        r.unloading_mask = mem.get("unloading_condition")
        self._push_goal()

    def _push_goal(self) -> None:
        mem = self.memory
        goal = mem.get("goal_position")
        lo, hi = mem.get("min_angle_limit"), mem.get("max_angle_limit")
        if (lo, hi) != (0, 0) and self.motor.regs.mode is MotorMode.POSITION:
            goal = max(lo, min(hi, goal))  # single-turn: the angle limits clamp the goal
        self.motor.regs.goal_position = goal + self._frame_offset

    @property
    def _frame_offset(self) -> int:
        """Encoder steps → reported steps: present = encoder − offset − whole turns reset."""
        return self.memory.get("offset") + self._turn_offset

    def _pull_present(self, address: int = 0, length: int = 256) -> None:
        """Present values from the motor into the registers a read of ``length`` bytes at ``address`` covers (the
        others are refreshed by the read that covers them). Only the covered values are computed and their bytes
        set one by one: six servos at 500 Hz, where to_bytes and slice assignment cost more than the values."""
        if address == STATUS_ADDRESS and length == STATUS_LENGTH:
            self._pull_status_block()
            return
        span = PRESENT_SPANS.get((address, length))
        if span is None:
            span = present_span(address, length)
        if not span:
            return
        s, live = self.motor.state, self.memory.live
        word = live[_OFFSET_ADDRESS] | live[_OFFSET_ADDRESS + 1] << 8  # the word memory.get("offset") reads
        if word >> _OFFSET_SIGN & 1:
            word = -(word & ~(1 << _OFFSET_SIGN))
        offset = word + self._turn_offset  # _frame_offset
        for k, address, size, bit, lo, hi in span:
            if k == 0:
                value = round(s.position_steps) - offset
            elif k == 1:
                value = round(s.speed_steps_s / (SPEED_UNIT_FINE if live[_PHASE] & 0x04 else SPEED_UNIT_COARSE))
            elif k == 2:
                value = round(s.load_permille)
            elif k == 3:
                value = round(s.voltage_v * 10.0)
            elif k == 4:
                value = round(s.temperature_c)
            elif k == 5:
                value = int(s.faults) & 0xFF
            elif k == 6:
                value = int(s.moving)
            elif k == 7:
                value = self.motor.regs.goal_position - offset
            else:
                value = round(s.current_a / 6.5e-3)
            value = lo if value < lo else hi if value > hi else value  # ServoMemory.set's clamp, per register
            if value < 0 and bit is not None:
                value = (1 << bit) | -value
            if size == 1:
                live[address] = value
            else:
                live[address] = value & 0xFF
                live[address + 1] = value >> 8

    def _pull_status_block(self) -> bytes:
        """:meth:`_pull_present` of the driver's 500 Hz read (its five values), without the per-register loop: the
        same values, clamps and sign-magnitude words, packed at once. Returns the block's bytes
        (packed, then copied into live memory: cheaper than packing into it and reading it back)."""
        s, live = self.motor.state, self.memory.live
        word = live[_OFFSET_ADDRESS] | live[_OFFSET_ADDRESS + 1] << 8  # the word memory.get("offset") reads
        if word >> _OFFSET_SIGN & 1:
            word = -(word & ~(1 << _OFFSET_SIGN))
        pos = round(s.position_steps) - (word + self._turn_offset)
        pos = _POS_LO if pos < _POS_LO else _POS_HI if pos > _POS_HI else pos
        speed = round(s.speed_steps_s / (SPEED_UNIT_FINE if live[_PHASE] & 0x04 else SPEED_UNIT_COARSE))
        speed = _SPD_LO if speed < _SPD_LO else _SPD_HI if speed > _SPD_HI else speed
        load = round(s.load_permille)
        load = _LOAD_LO if load < _LOAD_LO else _LOAD_HI if load > _LOAD_HI else load
        volt = round(s.voltage_v * 10.0)
        temp = round(s.temperature_c)
        live[STATUS_ADDRESS:_STATUS_END] = block = STATUS_PACK.pack(
            (1 << _POS_BIT) | -pos if pos < 0 else pos,
            (1 << _SPD_BIT) | -speed if speed < 0 else speed,
            (1 << _LOAD_BIT) | -load if load < 0 else load,
            _VOLT_LO if volt < _VOLT_LO else _VOLT_HI if volt > _VOLT_HI else volt,
            _TEMP_LO if temp < _TEMP_LO else _TEMP_HI if temp > _TEMP_HI else temp,
        )  # fmt: skip
        return block

    def _recentre(self, position: int) -> None:
        """Make the present position read ``position`` by moving the offset (EEPROM) and the whole-turn count."""
        total = round(self.motor.state.position_steps) - position
        offset = (total + 2048) % STEPS_PER_TURN - 2048
        self._turn_offset = total - offset
        self.memory.set("offset", offset)
        self.memory.persist_eeprom()
        self.memory.set("goal_position", position)
        self._push_goal()

    def _offset_cal(self, position: int) -> bytes:
        self._recentre(position)
        return b""

    def _reset_turns(self) -> None:
        present = round(self.motor.state.position_steps) - self._frame_offset
        self._turn_offset += (present // STEPS_PER_TURN) * STEPS_PER_TURN
        self._push_goal()


def listening(servos: Iterable[ServoEmulator], baud: int, now: float) -> list[ServoEmulator]:
    """The servos that hear the bus at ``baud`` and are online at ``now``: ``s.baud == baud and s.online(now)``,
    read from the registers without the calls (the bus asks for every packet, a few thousand servos a second)."""
    return [
        s for s in servos
        if _BAUD_BY_CODE[s.memory.live[_BAUD]] == baud and not s.faults.unplugged and now >= s.offline_until
    ]  # fmt: skip


def bauds(servos: Iterable[ServoEmulator]) -> set[int]:
    """``{s.baud for s in servos}``, read from the baud register without the property."""
    return {_BAUD_BY_CODE[s.memory.live[_BAUD]] for s in servos}


def servos_by_id(servos: Iterable[ServoEmulator]) -> dict[int, ServoEmulator]:
    """``{s.servo_id: s for s in servos}``, read from the ID register without the property."""
    return {s.memory.live[_ID]: s for s in servos}


def power_on_overrides(servo_id: int, return_delay_register: int, mode: int, torque_enable: bool) -> dict[str, int]:
    """EEPROM/RAM values of a servo as installed on the arm: configured id, return delay and mode, multi-turn."""
    return {
        "id": servo_id,
        "return_delay": return_delay_register,
        "mode": mode,
        "min_angle_limit": 0,
        "max_angle_limit": 0,
        "torque_enable": int(torque_enable),
    }


def eeprom_path(directory: Path | None, servo_id: int) -> Path | None:
    return None if directory is None else directory / f"servo_{servo_id}.json"
