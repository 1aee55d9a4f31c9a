"""ServoSlot.update (unwrapping and plausibility inlined) against the helpers it inlines."""

from __future__ import annotations

import math
import random

from aet_rt.devices.health import HealthTracker
from aet_rt.devices.servo_model import (
    MAX_SHAFT_SPEED_STEPS_S,
    POSITION_SLACK_STEPS,
    RESEED_AFTER,
    ServoSlot,
)
from aet_rt.state import NEVER
from aet_rt.state.records import servo_feedback
from protocols.sts import RAD_PER_STEP, STEPS_PER_REV

from .scripted import servo_bus_config


def unwrap_position(previous: int | None, stamp: float, raw: int, speed_rad_s: float, now: float) -> int:
    """The multi-turn position nearest to where the previous one and the present speed predict (the old helper)."""
    if previous is None or stamp == NEVER:
        return raw
    speed = 0.0 if math.isnan(speed_rad_s) else speed_rad_s / RAD_PER_STEP
    predicted = previous + speed * (now - stamp)
    return raw + STEPS_PER_REV * round((predicted - raw) / STEPS_PER_REV)


class _Reference:
    """ServoSlot.update before the inlining: unwrap_position, then a separate plausibility check."""

    def __init__(self) -> None:
        self.position_steps: int | None = None
        self.stamp = NEVER
        self.implausible_in_row = 0

    def update(self, speed_rad_s: float, position: int | None, arrival: float) -> bool:
        unwrapped = None
        if position is not None:
            unwrapped = unwrap_position(self.position_steps, self.stamp, position, speed_rad_s, arrival)
        speed = speed_rad_s / RAD_PER_STEP
        plausible = True
        if abs(speed) > 1.5 * MAX_SHAFT_SPEED_STEPS_S:
            plausible = False
        elif unwrapped is not None and self.position_steps is not None and self.stamp != NEVER:
            predicted = self.position_steps + speed * (arrival - self.stamp)
            plausible = abs(unwrapped - predicted) <= POSITION_SLACK_STEPS + 2 * MAX_SHAFT_SPEED_STEPS_S * (
                arrival - self.stamp
            )
        if not plausible:
            self.implausible_in_row += 1
            if self.implausible_in_row < RESEED_AFTER:
                return False
        self.implausible_in_row = 0
        if unwrapped is not None:
            self.position_steps = unwrapped
        self.stamp = arrival
        return True


def test_update_takes_and_refuses_what_the_separate_helpers_did() -> None:
    rng = random.Random(11)
    spec = servo_bus_config().servos[0]
    refused = 0
    for _ in range(40):
        slot, ref = ServoSlot(spec, 0, 0, None, HealthTracker()), _Reference()
        t, raw = 0.0, rng.randrange(4096)
        for _ in range(200):
            t += rng.choice((0.002, 0.002, 0.004, 0.1))
            steps_s = rng.choice((0.0, rng.uniform(-3000, 3000), rng.uniform(-9000, 9000), math.nan))
            raw = rng.choice(((raw + rng.randrange(-80, 80)) % 4096, rng.randrange(4096), raw))
            position = None if rng.random() < 0.05 else raw
            fb = servo_feedback(math.nan, steps_s * RAD_PER_STEP, 0.0, 6.0, 30.0, 0, False)
            took = slot.update(fb, position, t, False)
            assert took == ref.update(fb.speed_rad_s, position, t)
            assert (slot.position_steps, slot.stamp, slot.implausible_in_row) == (
                ref.position_steps,
                ref.stamp,
                ref.implausible_in_row,
            )
            refused += not took
    assert refused > 100  # the refusals and re-seeds were exercised
