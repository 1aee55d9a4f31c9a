"""Where the STS servo emulator's present values live in the control table, for its reads.

:meth:`ServoEmulator._pull_present <aet_rt.sim.servo_bus.servo.ServoEmulator._pull_present>` computes only the values
a read covers (:func:`present_span`); the driver's 500 Hz read of the first five is packed at once (``STATUS_*``).
"""

from __future__ import annotations

import struct
from itertools import pairwise

from protocols.sts.table import BY_NAME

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
