"""Scheduler on virtual time: order, dividers and phases, skips, overruns, exception isolation, validation."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from aet_rt.runtime import (
    RealClock,
    Scheduler,
    SchedulerEvent,
    TaskContext,
    TaskDisabled,
    TaskFailed,
    TaskOverrun,
    TaskShed,
    TaskSpec,
    TaskSpecError,
    TicksSkipped,
    VirtualClock,
)
from aet_rt.runtime.testing import virtual_test

Fn = Callable[[TaskContext], None]


def noop(ctx: TaskContext) -> None:
    pass


def spec(
    name: str, rate: float, fn: Fn = noop, *, phase: int = 0, priority: int = 0, budget_us: float = 500
) -> TaskSpec:
    return TaskSpec(name=name, rate_hz=rate, budget_us=budget_us, fn=fn, phase=phase, priority=priority)


def vehicle_table(log: list[tuple[int, str]]) -> list[TaskSpec]:
    def rec(name: str) -> Fn:
        return lambda ctx: log.append((ctx.tick, name))

    # Declared out of rate order on purpose.
    return [
        spec("position", 100, rec("position"), phase=7, priority=2),
        spec("geometric", 100, rec("geometric"), phase=7, priority=1),
        spec("tension", 200, rec("tension"), phase=1),
        spec("ekf", 1000, rec("ekf")),
        spec("speed", 500, rec("speed")),
    ]


@virtual_test
async def test_rate_monotonic_then_priority_order(clock: VirtualClock) -> None:
    log: list[tuple[int, str]] = []
    sched = Scheduler(vehicle_table(log), clock)
    assert sched.order == ("ekf", "speed", "tension", "geometric", "position")
    await sched.run(duration=0.02)
    tick7 = [name for tick, name in log if tick == 7]
    assert tick7 == ["ekf", "geometric", "position"]
    tick6 = [name for tick, name in log if tick == 6]
    assert tick6 == ["ekf", "speed", "tension"]


@virtual_test
async def test_dividers_and_phases_give_exact_counts(clock: VirtualClock) -> None:
    log: list[tuple[int, str]] = []
    sched = Scheduler(vehicle_table(log), clock)
    seconds = 3.0
    snap = await sched.run(duration=seconds)
    assert snap.ticks == 3000 and snap.skipped_ticks == 0
    runs = {t.name: t.runs for t in snap.tasks}
    assert runs == {"ekf": 3000, "speed": 1500, "tension": 600, "geometric": 300, "position": 300}
    assert {tick % 10 for tick, name in log if name == "position"} == {7}
    assert {tick % 5 for tick, name in log if name == "tension"} == {1}
    assert {tick % 2 for tick, name in log if name == "speed"} == {0}
    assert snap.task("tension").achieved_hz == pytest.approx(200.0, rel=1e-3)


@virtual_test
async def test_deadlines_are_an_absolute_grid(clock: VirtualClock) -> None:
    seen: list[TaskContext] = []
    sched = Scheduler([spec("ekf", 1000, seen.append)], clock)
    await sched.run(duration=1.0)
    assert len(seen) == 1000
    assert all(c.now == c.deadline == sched.deadline(c.tick) for c in seen)
    assert seen[-1].deadline == pytest.approx(seen[0].deadline + 0.999, abs=1e-12)
    assert all(c.dt == pytest.approx(0.001, abs=1e-12) for c in seen)


@pytest.mark.parametrize(
    ("rate", "field"),
    [(300.0, "rate_hz"), (0.0, "rate_hz"), (2000.0, "rate_hz"), (float("nan"), "rate_hz")],
)
def test_refuses_rates_that_do_not_divide(rate: float, field: str) -> None:
    table = [spec("ekf", 1000), spec("odd", rate)]
    with pytest.raises(TaskSpecError) as err:
        Scheduler(table, RealClock(), master_rate_hz=1000)
    assert err.value.task == "odd" and err.value.field == field


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ([spec("a", 100, phase=10)], "phase"),
        ([spec("a", 100, phase=-1)], "phase"),
        ([spec("a", 100, budget_us=0)], "budget_us"),
        ([spec("a", 100), spec("a", 50)], "name"),
        ([], "tasks"),
    ],
)
def test_refuses_bad_tables(table: list[TaskSpec], field: str) -> None:
    with pytest.raises(TaskSpecError) as err:
        Scheduler(table, RealClock(), master_rate_hz=1000)
    assert err.value.field == field


@virtual_test
async def test_late_tick_is_skipped_counted_and_not_caught_up(clock: VirtualClock) -> None:
    events: list[SchedulerEvent] = []
    ekf_ctx: list[TaskContext] = []

    def ekf(ctx: TaskContext) -> None:
        ekf_ctx.append(ctx)
        if ctx.tick == 100:
            clock.advance(3.5e-3)  # a 3.5 ms stall inside the tick

    table = [spec("ekf", 1000, ekf, budget_us=5000), spec("speed", 500), spec("position", 100, phase=1)]
    sched = Scheduler(table, clock, on_event=events.append)
    snap = await sched.run(duration=1.0)
    # Tick 100 ends at +3.5 ms: ticks 101 and 102 are skipped, 103 runs 0.5 ms late (below the 1 ms threshold).
    assert snap.skipped_ticks == 2
    assert [c.tick for c in ekf_ctx if 99 <= c.tick <= 104] == [99, 100, 103, 104]
    late = next(c for c in ekf_ctx if c.tick == 103)
    assert late.now - late.deadline == pytest.approx(0.5e-3)
    assert late.dt == pytest.approx(3.5e-3)  # measured, not nominal
    assert snap.task("ekf").runs == 998 and snap.task("ekf").skips == 2
    # speed: shed in tick 100 (it would start after tick 101's deadline) + its slot at 102 skipped.
    assert snap.task("speed").runs == 498 and snap.task("speed").skips == 2
    assert snap.task("position").skips == 1 and snap.task("position").runs == 99  # slot 101
    assert TicksSkipped(101, 2, pytest.approx(2.5e-3)) in events  # type: ignore[arg-type]
    assert TaskShed("speed", 100) in events


@virtual_test
async def test_skip_threshold_skips_a_late_start(clock: VirtualClock) -> None:
    ran: list[int] = []
    sched = Scheduler([spec("ekf", 1000, lambda c: ran.append(c.tick))], clock, skip_threshold_s=0.4e-3)

    async def stall() -> None:
        await clock.sleep_until(sched.deadline(50) + 0.5e-3)
        clock.advance(0.95e-3)  # between ticks: tick 51 will start 0.45 ms late

    snap = await sched.run(duration=0.1, side=[stall()])
    assert 51 not in ran and 52 in ran
    assert snap.skipped_ticks == 1 and snap.task("ekf").runs == 99


@virtual_test
async def test_budget_overruns_and_consecutive_overruns(clock: VirtualClock) -> None:
    events: list[SchedulerEvent] = []

    def tension(ctx: TaskContext) -> None:
        slow = 10 <= ctx.tick // 5 < 15  # runs 10..14 of this 200 Hz task overrun
        clock.advance(150e-6 if slow else 50e-6)

    streaks: list[int] = []

    def watch(ctx: TaskContext) -> None:
        streaks.append(sched.stats["tension"].consecutive_overruns)

    sched = Scheduler(
        [spec("tension", 200, tension, budget_us=100), spec("watch", 200, watch, phase=1)],
        clock,
        master_rate_hz=1000,
        on_event=events.append,
    )
    snap = await sched.run(duration=0.2)
    t = snap.task("tension")
    assert (t.runs, t.overruns, t.max_consecutive_overruns, t.consecutive_overruns) == (40, 5, 5, 0)
    assert [e.consecutive for e in events if isinstance(e, TaskOverrun)] == [1, 2, 3, 4, 5]
    assert streaks[9:16] == [0, 1, 2, 3, 4, 5, 0]
    assert t.exec_time.max == pytest.approx(150e-6)


@virtual_test
async def test_exceptions_are_isolated_then_task_disabled(clock: VirtualClock) -> None:
    events: list[SchedulerEvent] = []
    others: list[int] = []

    def flaky(ctx: TaskContext) -> None:
        if ctx.tick in (10, 20, 21, 22, 23):
            raise ValueError(f"bad sample at {ctx.tick}")

    table = [spec("shape", 1000, flaky), spec("speed", 500, lambda c: others.append(c.tick))]
    sched = Scheduler(table, clock, max_consecutive_exceptions=3, on_event=events.append)
    snap = await sched.run(duration=0.1)
    shape = snap.task("shape")
    assert shape.exceptions == 4 and not shape.enabled  # 10, then 20-22 → disabled before 23
    assert shape.runs == 23 and shape.last_error == "ValueError: bad sample at 22"
    assert sched.disabled["shape"] == TaskDisabled("shape", 22, sched.deadline(22), 3, "ValueError: bad sample at 22")
    assert [e.consecutive for e in events if isinstance(e, TaskFailed)] == [1, 1, 2, 3]
    assert len(others) == 50  # the healthy task never missed a slot
    sched.enable("shape")
    assert sched.stats["shape"].consecutive_exceptions == 0 and "shape" not in sched.disabled


@virtual_test
async def test_broken_hook_and_side_task_do_not_stop_the_loop(clock: VirtualClock) -> None:
    def hook(event: SchedulerEvent) -> None:
        raise RuntimeError("mode logic bug")

    def boom(ctx: TaskContext) -> None:
        raise KeyError("x")

    async def status() -> None:
        await clock.sleep(0.01)
        raise OSError("log disk full")

    sched = Scheduler([spec("a", 100, boom)], clock, master_rate_hz=1000, on_event=hook, max_consecutive_exceptions=99)
    snap = await sched.run(duration=0.1, side=[status()])
    assert snap.task("a").exceptions == 10 and snap.hook_errors == 11  # 10 TaskFailed + 1 SideTaskFailed


@virtual_test
async def test_side_work_runs_beside_ticks_and_is_cancelled_on_stop(clock: VirtualClock) -> None:
    lines: list[tuple[float, int]] = []
    sched = Scheduler([spec("ekf", 1000)], clock)

    async def status_line() -> None:
        k = 0
        while True:
            k += 1
            await clock.sleep_until(k * 0.25 + 0.5e-3)  # between ticks: same-instant order is undefined in asyncio
            lines.append((clock.now(), sched.snapshot().window_ticks))
            sched.reset_window()

    snap = await sched.run(duration=1.0, side=[status_line()])
    assert [n for _, n in lines] == [250, 250, 250, 250]  # ticks at 1 ms .. 1000 ms; the run ends at 1.001 s
    assert snap.status_line().startswith("tick late p50 0µs p99 0µs skipped 0 | load 0.0% | ekf ")


@virtual_test
async def test_stop_from_a_task(clock: VirtualClock) -> None:
    box: list[Scheduler] = []

    def stopper(ctx: TaskContext) -> None:
        if ctx.tick == 41:
            box[0].stop()

    box.append(Scheduler([spec("ekf", 1000, stopper)], clock))
    snap = await box[0].run()
    assert snap.ticks == 42
