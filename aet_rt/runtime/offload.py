"""Getting heavy work off the tick.

A CPU-bound thread in the loop's process starves the loop through the GIL (83 % missed ticks measured), so there
are two sanctioned ways out:

* ``ProcessOffload`` — whole jobs (a plot, a map, a large planning solve, anything > ~1 ms of CPU or that calls into
  C without releasing the GIL) go to a spawn-context ``ProcessPoolExecutor``; ``await offload.run(fn, *args)``.
  Arguments and results are pickled, so keep them small; ``fn`` must be importable (module level).
* ``SliceRunner`` — work that needs the loop's own state or is cheap per step but long overall (e.g. refining a
  trajectory, walking a large table) is written as a generator that yields often; the scheduler steps it in the
  idle time after each tick, never past a per-slice budget nor into the next tick's guard band.

Under virtual time ``SliceRunner`` is deterministic (steps cost zero virtual time unless they advance the clock;
``max_steps`` bounds a slice). ``ProcessOffload`` works on the virtual loop too, but virtual time does not wait for
the worker: a timeout around it fires as soon as the loop has nothing else to do.
"""

from __future__ import annotations

import asyncio
import collections
import functools
import multiprocessing
from collections.abc import Callable, Generator
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from aet_rt.runtime.clock import Clock

T = TypeVar("T")


class ProcessOffload:
    """A small spawn-context process pool returning awaitables; use as ``async with ProcessOffload() as off``."""

    def __init__(self, max_workers: int = 1) -> None:
        self._pool = ProcessPoolExecutor(max_workers=max_workers, mp_context=multiprocessing.get_context("spawn"))

    async def run(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._pool, functools.partial(fn, *args, **kwargs))

    def close(self, wait: bool = True) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=True)

    async def __aenter__(self) -> ProcessOffload:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()


class _Job:
    __slots__ = ("future", "gen", "name", "steps")

    def __init__(self, gen: Generator[None, None, Any], future: asyncio.Future[Any], name: str) -> None:
        self.gen, self.future, self.name, self.steps = gen, future, name, 0


class SliceRunner:
    """Steps generator jobs in the scheduler's idle time; pass it as ``Scheduler(..., idle=runner)``.

    Each slice runs steps of the oldest job while ``clock.now()`` is before ``min(until, start + slice_budget)``
    and at most ``max_steps`` steps. A job's return value (``StopIteration.value``) or exception resolves the
    future returned by ``submit``.
    """

    def __init__(self, slice_budget_us: float = 200.0, max_steps: int = 1000) -> None:
        self.slice_budget_s = slice_budget_us * 1e-6
        self.max_steps = max_steps
        self._jobs: collections.deque[_Job] = collections.deque()
        self.slices = 0
        self.steps = 0

    @property
    def pending(self) -> int:
        return len(self._jobs)

    def submit(self, gen: Generator[None, None, T], name: str = "job") -> asyncio.Future[T]:
        future: asyncio.Future[T] = asyncio.get_running_loop().create_future()
        self._jobs.append(_Job(gen, future, name))
        return future

    def run_slice(self, clock: Clock, until: float) -> None:
        start = clock.now()
        stop_at = min(until, start + self.slice_budget_s)
        if not self._jobs or start >= stop_at:
            return
        self.slices += 1
        steps = 0
        while self._jobs and steps < self.max_steps and clock.now() < stop_at:
            job = self._jobs[0]
            steps += 1
            if self._step(job):
                self._jobs.popleft()
        self.steps += steps

    def _step(self, job: _Job) -> bool:
        """One step; True when the job is finished (result, exception or cancelled)."""
        if job.future.cancelled():
            job.gen.close()
            return True
        try:
            next(job.gen)
        except StopIteration as stop:
            job.future.set_result(stop.value)
            return True
        except Exception as exc:
            job.future.set_exception(exc)
            return True
        job.steps += 1
        return False
