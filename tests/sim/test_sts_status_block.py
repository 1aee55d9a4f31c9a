"""The servo emulator's packed pull of the driver's status read gives the bytes of the per-register loop."""

from __future__ import annotations

import random

from aet_rt.sim.servo_motor import ServoMotor
from aet_rt.sim.sts_servo import ServoEmulator
from protocols.sts.table import BY_NAME

START = BY_NAME["present_position"].address
LENGTH = BY_NAME["present_temperature"].end - START


def test_packed_pull_matches_the_register_loop() -> None:
    rng = random.Random(7)
    servo = ServoEmulator(ServoMotor())
    assert BY_NAME.get("lock") is not None and BY_NAME["lock"].end == START  # (START - 1, LENGTH + 1): the loop
    for k in range(5000):
        s = servo.motor.state
        big = k % 5 == 0  # beyond every register's range now and then: the clamps
        s.position_steps = rng.uniform(-1e5, 1e5) if big else rng.uniform(-5000.0, 9000.0)
        s.speed_steps_s = rng.uniform(-2e5, 2e5) if big else rng.uniform(-3000.0, 3000.0)
        s.load_permille = rng.uniform(-5000.0, 5000.0) if big else rng.uniform(-1000.0, 1000.0)
        s.voltage_v = rng.uniform(-5.0, 40.0)
        s.temperature_c = rng.uniform(-300.0, 300.0)
        servo.memory.set("phase", rng.choice((0, 0x04)))
        servo.memory.set("offset", rng.randint(-2047, 2047))
        servo._turn_offset = rng.choice((0, 4096, -8192))
        servo._pull_present(START, LENGTH)
        packed = bytes(servo.memory.live[START : START + LENGTH])
        servo.memory.live[START : START + LENGTH] = bytes(LENGTH)
        servo._pull_present(START - 1, LENGTH + 1)  # the same registers, through the generic loop
        assert bytes(servo.memory.live[START : START + LENGTH]) == packed
