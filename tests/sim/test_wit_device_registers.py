"""WitDevice mirrors each sample into its data registers when the register file is next read (not at every
sample): what a read sees is what an eager store would have left."""

from __future__ import annotations

import numpy as np

from aet_rt.sim.end_disks import EndDiskTruth
from aet_rt.sim.imu.device import WitDevice
from protocols.witmotion.commands import UNLOCK_KEY
from protocols.witmotion.registers import Register


def _truth(tilt: float) -> EndDiskTruth:
    c, s = np.cos(tilt), np.sin(tilt)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return EndDiskTruth.from_arrays(
        0.0, np.stack([rx] * 3), np.full((3, 3), 0.1), np.tile([0.0, 0.0, 9.8], (3, 1)), np.zeros((3, 3))
    )


def test_a_read_sees_the_last_sample() -> None:
    lazy, eager = WitDevice(np.random.default_rng(3)), WitDevice(np.random.default_rng(3))
    for k in range(5):
        lazy.sample(_truth(0.1 * k), 1, 0.01 * k, 1.0)
        eager._store(eager.sample(_truth(0.1 * k), 1, 0.01 * k, 1.0))  # what sample() used to do
    assert lazy.register_block(Register.ROLL, 3) == eager._registers[Register.ROLL : Register.ROLL + 3]
    assert lazy.registers == eager._registers and lazy.registers[Register.ROLL] != 0


def test_a_replaced_register_file_drops_the_pending_outputs() -> None:
    device = WitDevice(np.random.default_rng(0))
    device.sample(_truth(0.3), 2, 0.0, 0.0)
    assert device.command(Register.KEY, UNLOCK_KEY, 0.0)
    device.sample(_truth(0.4), 2, 0.01, 0.0)
    assert device.command(Register.SAVE, 0x01, 0.02)  # factory defaults
    assert device.registers[Register.AX] == 0 and device.registers[Register.ROLL] == 0
