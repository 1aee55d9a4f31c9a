"""The tick's fast paths give the figures of the plain ones: batched histograms, the due table, chained clock reads."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from aet_rt.runtime import LogHistogram, Scheduler, TaskContext, TaskSpec, VirtualClock
from aet_rt.runtime import scheduler as scheduler_module
from aet_rt.runtime.testing import virtual_test


def _bin_one_by_one(samples: list[float]) -> tuple[list[int], float, float, float]:
    """Reference: each sample binned on arrival, the histogram's arithmetic before batching."""
    h = LogHistogram()
    counts = [0] * len(h._counts)
    total, hi, lo = 0.0, 0.0, math.inf
    for x in samples:
        if x <= 0.0:
            x, i = 0.0, 0
        elif x < h._lo:
            i = 1
        else:
            i = min(int((math.log(x) - h._log_lo) * h._scale) + 2, h._n + 2)
        counts[i] += 1
        total += x
        hi, lo = max(hi, x), min(lo, x)
    return counts, total, hi, lo


def test_batched_histogram_is_bit_identical_to_binning_each_sample() -> None:
    rng = np.random.default_rng(4)
    samples = [float(x) for x in rng.lognormal(np.log(80e-6), 1.5, 5000)] + [0.0, -3e-6, 2e-7, 7.0]
    h = LogHistogram()
    for k, x in enumerate(samples):
        h.add(x)
        if k == 1500:
            assert h.count == 1501  # reads in between see every sample so far
            assert h.max == max(max(samples[:1501]), 0.0)
    assert len(h.pending) < LogHistogram.FOLD_AT  # folded on its own when nobody reads
    counts, total, hi, lo = _bin_one_by_one(samples)
    h.fold()
    assert h._counts == counts
    assert (h.total, h.max, h.min, h.count) == (total, hi, lo, len(samples))
    assert max(samples) == 7.0 and h._counts[-1] == 1  # the overflow bucket
    summary = h.summary()
    assert not h.pending and summary.count == len(samples) and summary.mean == total / len(samples)


@pytest.mark.parametrize("n", [5, 127, 128, 1000])
def test_loop_and_vector_folds_agree_with_one_by_one(n: int) -> None:
    rng = np.random.default_rng(n)
    samples = [float(x) for x in rng.lognormal(np.log(50e-6), 2.0, n)]
    samples[::7] = [-1e-6 if k % 2 else 0.0 for k in range(len(samples[::7]))]
    h = LogHistogram()
    h.pending.extend(samples)
    h.fold()
    assert (h._counts, h.total, h.max, h.min, h.count) == (*_bin_one_by_one(samples), len(samples))


def test_reset_keeps_the_pending_list_object() -> None:
    h = LogHistogram()
    append = h.pending.append
    append(1e-3)
    h.reset()
    assert h.count == 0
    append(2e-3)  # a holder of the old bound append still feeds this histogram
    assert h.count == 1 and h.max == 2e-3


def _recorder(got: dict[str, list[int]], name: str) -> Callable[[TaskContext], None]:
    return lambda ctx: got[name].append(ctx.tick)


@pytest.mark.parametrize("tabulate", [True, False])
def test_due_table_and_its_fallback_run_the_same_ticks(monkeypatch: pytest.MonkeyPatch, tabulate: bool) -> None:
    # dividers 101 and 103: a cycle of 10403 ticks, over the table limit unless raised
    if tabulate:
        monkeypatch.setattr(scheduler_module, "_MAX_CYCLE", 20_000)
    master = 101.0 * 103.0
    got: dict[str, list[int]] = {"a": [], "b": [], "c": []}
    table = [TaskSpec(name=n, rate_hz=r, budget_us=100, fn=_recorder(got, n), phase=p)
             for n, r, p in (("a", master, 0), ("b", master / 101, 7), ("c", master / 103, 100))]

    @virtual_test
    async def main(clock: VirtualClock) -> None:
        sched = Scheduler(table, clock, master_rate_hz=master)
        assert sched._cycle == (10403 if tabulate else 0)
        await sched.run(duration=0.1)

    main()
    n = round(0.1 * master)
    assert got["a"] == list(range(n))
    assert got["b"] == [t for t in range(n) if (t - 7) % 101 == 0]
    assert got["c"] == [t for t in range(n) if (t - 100) % 103 == 0]


@virtual_test
async def test_chained_clock_reads_keep_start_and_exec_times(clock: VirtualClock) -> None:
    seen: list[tuple[str, float, float]] = []

    def work(name: str, cost: float) -> Callable[[TaskContext], None]:
        def fn(ctx: TaskContext) -> None:
            seen.append((name, ctx.now - ctx.deadline, ctx.dt))
            clock.advance(cost)

        return fn

    table = [TaskSpec(name="a", rate_hz=1000, budget_us=500, fn=work("a", 100e-6)),
             TaskSpec(name="b", rate_hz=500, budget_us=500, fn=work("b", 200e-6))]
    sched = Scheduler(table, clock)
    snap = await sched.run(duration=0.01)
    # b starts when a ends, 100 µs into its tick; its dt is its own period
    assert [round(late, 9) for name, late, _ in seen if name == "b"] == [100e-6] * 5
    assert [round(dt, 9) for name, _, dt in seen if name == "b"][1:] == [2e-3] * 4
    b = snap.task("b")
    assert b.exec_time.max == pytest.approx(200e-6) and b.lateness.max == pytest.approx(100e-6)
    assert snap.load == pytest.approx((10 * 100e-6 + 5 * 200e-6) / snap.window_s)


def test_virtual_clock_reads_the_loop_time_and_keeps_a_subclass_now() -> None:
    class Offset(VirtualClock):
        def now(self) -> float:
            return self.loop.time() + 5.0

    @virtual_test
    async def main(clock: VirtualClock) -> None:
        t0 = clock.now()
        await clock.sleep(0.25)
        assert clock.now() == clock.loop.time() == pytest.approx(t0 + 0.25)
        assert Offset(clock.loop).now() == clock.loop.time() + 5.0

    main()
