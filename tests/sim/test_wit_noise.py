"""NormalBlocks hands out exactly the per-sample draws, and leaves the generator where they would have."""

from __future__ import annotations

import numpy as np

from aet_rt.sim.imu.noise import BLOCK, NormalBlocks


def test_takes_are_the_per_sample_draws_and_sync_rewinds_to_them() -> None:
    plain, blocks = np.random.default_rng(11), NormalBlocks(np.random.default_rng(11))
    sizes = [9, 6, 9, 1, BLOCK + 3, 9, 9] * 40
    for k, n in enumerate(sizes):
        assert blocks.take(n) == plain.standard_normal(n).tolist()
        if k % 7 == 3:  # someone else draws in between (bit errors): the generator must be where plain's is
            blocks.sync()
            assert blocks.rng.random(5).tolist() == plain.random(5).tolist()
    blocks.sync()
    assert blocks.rng.bit_generator.state == plain.bit_generator.state


def test_sync_without_a_block_leaves_the_generator_alone() -> None:
    rng = np.random.default_rng(2)
    state = rng.bit_generator.state
    NormalBlocks(rng).sync()
    assert rng.bit_generator.state == state
