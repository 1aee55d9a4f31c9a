"""Standard normals for an emulated IMU's per-sample noise, drawn from its generator in blocks.

A numpy ``Generator`` fills ``standard_normal(a + b)`` with exactly the values of ``standard_normal(a)`` followed
by ``standard_normal(b)`` (the ziggurat keeps no state between values), so handing out a block's values in order
gives the per-sample draws bit for bit, for far less than a call per draw (3 IMUs × 200 Hz). The block runs ahead of
the generator, though: :meth:`NormalBlocks.sync` puts the generator where the per-sample draws would have left it,
and must come before anything else draws from it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

BLOCK = 576  # values per draw: 64 samples of 9


class NormalBlocks:
    """The standard normals of ``rng`` handed out in order, drawn ``BLOCK`` at a time."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._values: list[float] = []
        self._used = 0
        self._state: Mapping[str, Any] | None = None  # the generator's state before the block was drawn

    def take(self, n: int) -> list[float]:
        """The next ``n`` standard normals (what ``rng.standard_normal(n).tolist()`` would return now)."""
        used = self._used
        end = used + n
        if end > len(self._values):
            self.sync()
            self._state = self.rng.bit_generator.state
            self._values = self.rng.standard_normal(max(n, BLOCK)).tolist()
            used, end = 0, n
        self._used = end
        return self._values[used:end]

    def sync(self) -> None:
        """Rewind the generator to the block's start and draw only the values handed out; drop the rest."""
        if self._state is None:
            return
        self.rng.bit_generator.state = self._state
        if self._used:
            self.rng.standard_normal(self._used)
        self._state, self._values, self._used = None, [], 0
