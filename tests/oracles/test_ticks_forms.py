"""TimerfdTick and VirtualTick against the plain functions of tests.oracles.ticks, on the same inputs."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from aet_rt.runtime.ticks import TimerfdTick, VirtualTick
from tests.oracles.ticks import grid_index, read_expirations


@contextmanager
def _pipe() -> Iterator[tuple[int, int]]:
    r, w = os.pipe()
    os.set_blocking(r, False)
    try:
        yield r, w
    finally:
        os.close(r)
        os.close(w)


def test_timerfd_wake_up_counts_what_read_expirations_reads() -> None:
    """Two pipes fed the same 8-byte counts stand in for the timerfd: the tick's count is the oracle's."""
    rng = np.random.default_rng(5)
    tick = TimerfdTick(1e-3)
    seen: list[tuple[int, int]] = []
    with _pipe() as (r_tick, w_tick), _pipe() as (r_ref, w_ref):
        index = -1
        for _ in range(300):
            n = int(rng.integers(0, 4))  # 0: a spurious wake-up, nothing to read
            if n:
                for w in (w_tick, w_ref):
                    os.write(w, n.to_bytes(8, sys.byteorder))
            tick._on_readable(r_tick, lambda i, k: seen.append((i, k)))
            want = read_expirations(r_ref)
            if want:
                index += want
                assert seen[-1] == (index, want)
        assert tick.wakeups == len(seen) and tick.spurious == 300 - len(seen) > 0


class _FakeLoop:
    """``time`` and ``call_at``: all VirtualTick asks of a loop."""

    def __init__(self) -> None:
        self.now = 0.0

    def time(self) -> float:
        return self.now

    def call_at(self, when: float, callback: Callable[[], None]) -> Any:
        return _Handle()


class _Handle:
    def cancel(self) -> None:
        pass


def test_virtual_tick_index_is_the_grid_index_of_now() -> None:
    rng = np.random.default_rng(6)
    for first, period in ((0.0, 1e-3), (0.05, 1e-3), (1.25, 0.002), (0.0, 1.0 / 3.0)):
        loop = _FakeLoop()
        tick = VirtualTick(period)
        seen: list[tuple[int, int]] = []
        tick.start(loop, first, lambda i, k, seen=seen: seen.append((i, k)))  # type: ignore[arg-type,misc]
        last, k = -1, 0
        for _ in range(500):
            k += int(rng.integers(0, 4))  # on the grid, several deadlines late, or a repeat
            loop.now = first + k * period + float(rng.choice([0.0, 0.3, 0.999])) * period
            tick._fire()
            want = max(grid_index(loop.now, first, period), last + 1)
            assert seen[-1] == (want, want - last)
            last = want
