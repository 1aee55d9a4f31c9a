"""The servo bus's per-servo model: reel geometry, the slot a servo occupies, feedback decoding, unwrapping.

Pure bookkeeping for :mod:`aet_rt.devices.servo_bus` (no I/O).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from aet_rt.config.devices import MotorAxis, ServoSpec
from aet_rt.devices.health import HealthTracker
from aet_rt.state import N_MOTORS, NEVER, DeviceState, MotorDisplacement, ServoFeedback, frozen_floats
from aet_rt.state.records import servo_feedback
from protocols.records import record_maker
from protocols.sts import RAD_PER_STEP, STEPS_PER_REV, ServoRegister, register
from protocols.sts.table import DEFAULT_SPEED_UNIT

MAX_SHAFT_SPEED_STEPS_S = 4000.0
"""Above any shaft speed an STS3032 reaches (≈3400 steps/s unloaded at 6 V)."""
POSITION_SLACK_STEPS = 64
"""Position error allowed beyond what the speed bound explains (speed register filtering, quantisation)."""
RESEED_AFTER = 3
_SPEED_BOUND = 1.5 * MAX_SHAFT_SPEED_STEPS_S  # a reported speed beyond this is impossible
_motor_displacement = record_maker(MotorDisplacement)  # from frozen_floats: nothing for the class to check


@dataclass(frozen=True, slots=True)
class ReelGeometry:
    """Steps → tendon displacement: ``radius_m`` of the reels (the vehicle's ``motors.reel_radius_mm``);
    ``zero_steps`` per servo name; servos not named are zeroed at their first good reading when ``tare``, else
    at step 0. Positions are unwrapped across the register's turn (4096 steps) using the reported speed, so D
    stays continuous whether or not the servo counts turns itself."""

    radius_m: float = 0.01
    zero_steps: Mapping[str, int] = field(default_factory=dict)
    tare: bool = True


class ServoSlot:
    """One configured servo: its place on the bus and in motor order, its latest feedback and health."""

    __slots__ = (
        "active",
        "feedback",
        "health",
        "implausible_in_row",
        "index",
        "motor",
        "position_steps",
        "probe",
        "published_state",
        "spec",
        "speed_unit",
        "stamp",
        "zero_steps",
    )

    def __init__(self, spec: ServoSpec, index: int, motor: int, zero: int | None, health: HealthTracker) -> None:
        self.spec, self.index, self.motor, self.zero_steps, self.health = spec, index, motor, zero, health
        self.active = False
        self.speed_unit = DEFAULT_SPEED_UNIT
        self.feedback = ServoFeedback.unknown()
        self.stamp = NEVER
        self.position_steps: int | None = None
        self.implausible_in_row = 0
        self.probe = False  # out of the cycle but worth a PING now and then
        self.published_state: DeviceState | None = None

    @property
    def servo_id(self) -> int:
        return self.spec.id

    def hold(self) -> None:
        """This cycle's reply was unusable: keep the last values, flagged stale."""
        if self.stamp != NEVER and not self.feedback.stale:
            fb = self.feedback
            self.feedback = servo_feedback(
                fb.position_rad, fb.speed_rad_s, fb.load_fraction, fb.voltage_v, fb.temperature_c, fb.error_flags, True
            )

    def update(self, feedback: ServoFeedback, position: int | None, arrival: float, tare: bool) -> bool:
        """A checksum-valid reply arrived at ``arrival``; False (values not taken) if it is physically impossible.

        The 8-bit checksum passes one damaged frame in 256 (e.g. a frame that lost bytes and took its successor's):
        a position further from the prediction than the shaft can move, or a speed beyond any the servo reaches,
        is refused. Three refusals in a row that agree with each other are taken as the truth (re-seeded)."""
        # the multi-turn position nearest to where the previous one and the present speed predict, and its
        # plausibility, in one pass (3000 replies a second)
        previous, stamp, speed_rad_s = self.position_steps, self.stamp, feedback.speed_rad_s
        speed = speed_rad_s / RAD_PER_STEP
        plausible = not abs(speed) > _SPEED_BOUND
        unwrapped = position
        if position is not None and previous is not None and stamp != NEVER:
            dt = arrival - stamp
            predicted = previous + (0.0 if math.isnan(speed_rad_s) else speed) * dt
            unwrapped = position + STEPS_PER_REV * round((predicted - position) / STEPS_PER_REV)
            if plausible:
                bound = POSITION_SLACK_STEPS + 2 * MAX_SHAFT_SPEED_STEPS_S * dt
                plausible = abs(unwrapped - (previous + speed * dt)) <= bound
        if not plausible:
            self.implausible_in_row += 1
            if self.implausible_in_row < RESEED_AFTER:
                return False
            self.health.count("reseeds")
        self.implausible_in_row = 0
        self.feedback = feedback
        if unwrapped is not None:
            self.position_steps = unwrapped
            if self.zero_steps is None:
                self.zero_steps = unwrapped if tare else 0
        self.stamp = arrival
        self.health.good(arrival)
        return True


def motor_order(servos: Sequence[ServoSpec]) -> list[int]:
    """Bus positions sorted into motor order: by section, r before p."""
    return sorted(range(len(servos)), key=lambda i: (servos[i].section, servos[i].axis is not MotorAxis.R, i))


_BLOCK = struct.Struct("<HHHBB")
_FEEDBACK = ("present_position", "present_speed", "present_load", "present_voltage", "present_temperature")


class FeedbackDecoder:
    """Sync-read window bytes → :class:`ServoFeedback` (registers outside the window read NaN)."""

    def __init__(self, address: int, length: int) -> None:
        self.slots: list[tuple[ServoRegister, int] | None] = []
        for name in _FEEDBACK:
            reg = register(name)
            inside = reg.address >= address and reg.end <= address + length
            self.slots.append((reg, reg.address - address) if inside else None)
        # (start, end, sign mask) per register: decode_raw unrolled for the 500 Hz path (tests check they agree)
        self._layout = [
            None if slot is None else (slot[1], slot[1] + slot[0].size, _sign_mask(slot[0])) for slot in self.slots
        ]
        # The five registers are contiguous (56..63: u16 position, speed, load, u8 voltage, temperature): a window
        # holding them all is read with one struct unpack at their offset.
        self._length = length
        offsets = [None if slot is None else slot[1] for slot in self.slots]
        o = offsets[0]
        self._block = o if o is not None and offsets == [o, o + 2, o + 4, o + 6, o + 7] else None
        signs = [_sign_mask(slot[0]) if slot else 0 for slot in self.slots]
        self._p_sign, self._v_sign, self._l_sign = signs[0], signs[1], signs[2]

    def decode(self, data: bytes, speed_unit: float, error: int) -> tuple[ServoFeedback, int | None]:
        """The feedback and the raw position in steps (None if outside the window)."""
        if self._block is not None and len(data) == self._length:
            p, v, load, volt, temp = _BLOCK.unpack_from(data, self._block)
            if p & self._p_sign:  # sign-magnitude, as decode_raw
                p = -(p & ~self._p_sign)
            if v & self._v_sign:
                v = -(v & ~self._v_sign)
            if load & self._l_sign:
                load = -(load & ~self._l_sign)
            fb = servo_feedback(
                p * RAD_PER_STEP, v * (speed_unit * RAD_PER_STEP), load * 1e-3, volt * 0.1, temp * 1.0, error, False
            )
            return fb, p
        raw: list[int | None] = []
        for field_ in self._layout:
            if field_ is None:
                raw.append(None)
                continue
            start, end, sign = field_
            word = int.from_bytes(data[start:end], "little")
            raw.append(-(word & ~sign) if word & sign else word)  # sign-magnitude, as decode_raw
        scales = (RAD_PER_STEP, speed_unit * RAD_PER_STEP, 1e-3, 0.1, 1.0)
        si = [math.nan if r is None else r * k for r, k in zip(raw, scales, strict=True)]
        return servo_feedback(si[0], si[1], si[2], si[3], si[4], error, False), raw[0]


def _sign_mask(reg: ServoRegister) -> int:
    return 0 if reg.sign_bit is None else 1 << reg.sign_bit


def displacement(slots: Sequence[ServoSlot], radius_m: float) -> tuple[MotorDisplacement, float]:
    """D (m) and its rate in motor order, and the stamp of the oldest reading in it (NEVER if one is missing)."""
    d = [math.nan] * N_MOTORS  # Python floats (item sets cheaper than numpy's), frozen once and shared by the record
    rate = [math.nan] * N_MOTORS
    for s in slots:
        if s.position_steps is None or s.zero_steps is None:
            continue
        k = s.spec.direction * radius_m
        d[s.motor] = k * (s.position_steps - s.zero_steps) * RAD_PER_STEP
        rate[s.motor] = k * s.feedback.speed_rad_s
    record = _motor_displacement(frozen_floats(d, (N_MOTORS,)), frozen_floats(rate, (N_MOTORS,)))
    return record, min(s.stamp for s in slots)
