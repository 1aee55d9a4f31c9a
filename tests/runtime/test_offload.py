"""Offload: bounded slices between ticks (virtual time) and the process pool."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Generator

import pytest

from aet_rt.runtime import ProcessOffload, Scheduler, SliceRunner, TaskContext, TaskSpec, VirtualClock
from aet_rt.runtime.testing import virtual_test


def refine(clock: VirtualClock, steps: int, cost: float) -> Generator[None, None, int]:
    total = 0
    for i in range(steps):
        clock.advance(cost)  # each step "computes" for cost seconds
        total += i
        yield
    return total


@virtual_test
async def test_slices_fit_between_ticks_and_deliver_the_result(clock: VirtualClock) -> None:
    runner = SliceRunner(slice_budget_us=300, max_steps=1000)
    ekf_late: list[float] = []
    table = [TaskSpec(name="ekf", rate_hz=1000, budget_us=200, fn=lambda c: ekf_late.append(c.now - c.deadline))]
    sched = Scheduler(table, clock, idle=runner, idle_guard_s=100e-6)
    result: list[int] = []

    async def submit() -> None:
        result.append(await runner.submit(refine(clock, 500, 40e-6), name="trajectory"))
        sched.stop()

    snap = await sched.run(side=[submit()])
    assert result == [sum(range(500))]
    # 300 µs budget / 40 µs per step → 8 resumptions per slice (the 8th starts at 280 µs); 500 yields + the final
    # resumption that returns = 501 resumptions → 63 slices.
    assert runner.slices == 63 and runner.steps == 501
    assert snap.skipped_ticks == 0 and max(ekf_late) == 0.0  # the slices never delayed a tick


@virtual_test
async def test_slice_stops_at_the_guard_band(clock: VirtualClock) -> None:
    runner = SliceRunner(slice_budget_us=5000)

    def heavy_tick(ctx: TaskContext) -> None:
        clock.advance(700e-6)

    sched = Scheduler([TaskSpec(name="ekf", rate_hz=1000, budget_us=800, fn=heavy_tick)], clock, idle=runner)
    fut = runner.submit(refine(clock, 10, 50e-6))
    snap = await sched.run(duration=0.01)
    # 700 µs of tick work leaves 300 µs − 100 µs guard → 4 steps of 50 µs per tick (the 4th starts at 850 µs).
    assert runner.steps == 11 and fut.done() and snap.skipped_ticks == 0  # 10 yields + the returning resumption
    assert runner.slices == 3


@virtual_test
async def test_slice_job_exception_reaches_the_awaiter(clock: VirtualClock) -> None:
    def broken() -> Generator[None, None, int]:
        yield
        raise ZeroDivisionError("singular Jacobian")

    runner = SliceRunner()
    sched = Scheduler([TaskSpec(name="ekf", rate_hz=1000, budget_us=200, fn=lambda c: None)], clock, idle=runner)
    fut = runner.submit(broken())
    await sched.run(duration=0.005)
    with pytest.raises(ZeroDivisionError):
        fut.result()
    assert runner.pending == 0


def test_process_offload_returns_awaitable_results() -> None:
    async def main() -> list[int]:
        async with ProcessOffload(max_workers=1) as off:
            return list(await asyncio.gather(off.run(math.factorial, 20), off.run(pow, 3, 4)))

    assert asyncio.run(main()) == [math.factorial(20), 81]


@virtual_test
async def test_cancelled_slice_job_is_closed_not_stepped(clock: VirtualClock) -> None:
    closed: list[bool] = []

    def endless() -> Generator[None, None, None]:
        try:
            while True:
                yield
        finally:
            closed.append(True)

    runner = SliceRunner(max_steps=5)
    sched = Scheduler([TaskSpec(name="ekf", rate_hz=1000, budget_us=200, fn=lambda c: None)], clock, idle=runner)
    fut = runner.submit(endless())
    clock.loop.call_at(0.0105, fut.cancel)  # between ticks 9 and 10
    await sched.run(duration=0.02)
    assert closed == [True] and runner.pending == 0
    assert runner.steps == 5 * 10 + 1  # five steps in each of ticks 0..9, then one pass that finds it cancelled
