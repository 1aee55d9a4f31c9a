"""Two virtual runs of the same scenario produce identical traces (callbacks, times, events, stats), and the
trace is the stored one (tests/golden/seeded.py)."""

from __future__ import annotations

from typing import Any

from aet_rt.runtime import Scheduler, SchedulerEvent, TaskContext, TaskSpec, VirtualClock, run_virtual
from tests.golden.seeded import assert_stored


async def scenario() -> list[Any]:
    clock = VirtualClock.current()
    trace: list[Any] = []

    def task(name: str, cost: float) -> Any:
        def fn(ctx: TaskContext) -> None:
            trace.append((name, ctx.tick, ctx.now, ctx.dt))
            clock.advance(cost * (1 + (ctx.tick % 7) / 3))  # varying cost → occasional overruns and sheds
            if name == "tension" and ctx.tick % 97 == 1:
                raise ArithmeticError("slack")

        return fn

    def on_event(ev: SchedulerEvent) -> None:
        trace.append(ev)

    table = [
        TaskSpec(name="ekf", rate_hz=1000, budget_us=200, fn=task("ekf", 150e-6)),
        TaskSpec(name="speed", rate_hz=500, budget_us=300, fn=task("speed", 250e-6)),
        TaskSpec(name="tension", rate_hz=200, budget_us=200, phase=1, fn=task("tension", 100e-6)),
        TaskSpec(name="geometric", rate_hz=100, budget_us=500, phase=3, fn=task("geometric", 300e-6)),
    ]
    sched = Scheduler(table, clock, on_event=on_event, max_consecutive_exceptions=5)

    async def side(period: float) -> None:
        while True:
            await clock.sleep(period)
            trace.append(("side", period, clock.now()))
            clock.advance(period / 50)

    snap = await sched.run(duration=0.5, side=[side(0.0137), side(0.031)])
    trace.append(snap)
    return trace


def test_two_runs_give_identical_traces() -> None:
    first = run_virtual(scenario(), start=12.5)
    second = run_virtual(scenario(), start=12.5)
    assert first == second
    assert_stored("runtime.scheduler_trace", first)
    kinds = {type(x).__name__ for x in first}
    # The scenario must actually exercise skips, overruns, sheds and failures, or the comparison proves little.
    assert {"TicksSkipped", "TaskOverrun", "TaskShed", "TaskFailed", "SchedulerSnapshot"} <= kinds
    assert sum(1 for x in first if isinstance(x, tuple) and x[0] == "side") > 10
