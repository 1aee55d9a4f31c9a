"""The servo emulator's packed pull of the driver's status read gives the bytes of the per-register loop."""

from __future__ import annotations

import random

from aet_rt.sim.servo_bus.motor import ServoMotor
from aet_rt.sim.servo_bus.servo import ServoEmulator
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


def test_sync_read_of_the_block_answers_what_a_read_of_it_does() -> None:
    """sync_read's shortcut (the packed block's bytes, not read back from memory) gives the frame and memory of the
    general path: pull, memory.read, status."""
    rng = random.Random(3)
    fast, slow = ServoEmulator(ServoMotor()), ServoEmulator(ServoMotor())
    for _ in range(500):
        s = fast.motor.state
        s.position_steps, s.speed_steps_s = rng.uniform(-5000.0, 9000.0), rng.uniform(-3000.0, 3000.0)
        s.load_permille, s.voltage_v, s.temperature_c = rng.uniform(-1000.0, 1000.0), rng.uniform(5, 7), 31.0
        for name in ("position_steps", "speed_steps_s", "load_permille", "voltage_v", "temperature_c"):
            setattr(slow.motor.state, name, getattr(s, name))
        frame = fast.sync_read(START, LENGTH, 0.0)
        slow._pull_present(START, LENGTH)
        assert frame == slow._status(slow.memory.read(START, LENGTH))
        assert fast.memory.live == slow.memory.live


def test_goal_speed_sync_write_does_what_a_write_does() -> None:
    rng = random.Random(4)
    fast, slow = ServoEmulator(ServoMotor()), ServoEmulator(ServoMotor())
    address = BY_NAME["goal_speed"].address
    for _ in range(500):
        phase = rng.choice((0, 0x04))
        fast.memory.set("phase", phase)
        slow.memory.set("phase", phase)
        data = bytes((rng.randrange(256), rng.randrange(256)))
        fast.sync_write(address, data)
        slow._write(address, data)  # memory.write, then the firmware's reaction to each register touched
        assert fast.memory.live == slow.memory.live and fast.memory.saved == slow.memory.saved
        assert fast.motor.regs == slow.motor.regs
