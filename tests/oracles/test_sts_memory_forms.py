"""ServoMemory.get / set against the register table's readable codecs (decode_raw, encode_register), bit for bit,
for every register of the STS3032 table, in range and saturating past it."""

from __future__ import annotations

import numpy as np

from aet_rt.sim.servo_bus.memory import ServoMemory, encode_register
from protocols.sts.table import REGISTERS, decode_raw


def test_get_and_set_are_the_table_codecs_on_every_register() -> None:
    rng = np.random.default_rng(4)
    memory = ServoMemory()
    for reg in REGISTERS:
        span = reg.raw_max - reg.raw_min
        values = [reg.raw_min, reg.raw_max, 0, reg.raw_min - 1 - span, reg.raw_max + 1 + span]
        values += [int(v) for v in rng.integers(reg.raw_min, reg.raw_max + 1, 50)]
        for value in values:
            memory.set(reg.name, value)
            stored = bytes(memory.live[reg.address : reg.end])
            assert stored == encode_register(reg, value), (reg.name, value)
            assert memory.get(reg.name) == decode_raw(reg, stored), (reg.name, value)
