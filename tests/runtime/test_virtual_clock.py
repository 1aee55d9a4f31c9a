"""Clock semantics on virtual time: sleeps, deadlines, timeouts, ordering, misuse."""

from __future__ import annotations

import asyncio

import pytest

from aet_rt.runtime import Clock, RealClock, VirtualClock, VirtualTimeError, run_virtual
from aet_rt.runtime.testing import virtual_test
from tests.golden.seeded import assert_stored


def test_both_clocks_satisfy_the_protocol() -> None:
    async def main() -> None:
        assert isinstance(VirtualClock.current(), Clock)

    assert isinstance(RealClock(), Clock)
    run_virtual(main())


@virtual_test
async def test_sleep_advances_exactly(clock: VirtualClock) -> None:
    assert clock.now() == 0.0
    await clock.sleep(0.25)
    assert clock.now() == 0.25
    await clock.sleep(3600.0)  # an hour of virtual time, instantly
    assert clock.now() == 3600.25


@virtual_test(start=100.0)
async def test_start_time_and_sleep_until_lands_on_deadline(clock: VirtualClock) -> None:
    assert clock.now() == 100.0
    target = 100.0 + 7 * 0.001  # not exactly representable as now + dt
    await clock.sleep_until(target)
    assert clock.now() == target
    await clock.sleep_until(50.0)  # in the past: returns at once
    assert clock.now() == target


@virtual_test
async def test_timeout_context_raises_at_deadline(clock: VirtualClock) -> None:
    with pytest.raises(TimeoutError):
        async with clock.timeout(1.5):
            await clock.sleep(10.0)
    assert clock.now() == 1.5


@virtual_test
async def test_wait_for_returns_or_cancels(clock: VirtualClock) -> None:
    async def answer(delay: float) -> int:
        await clock.sleep(delay)
        return 42

    assert await clock.wait_for(answer(0.2), 1.0) == 42
    assert clock.now() == pytest.approx(0.2)
    inner = asyncio.ensure_future(answer(5.0))
    with pytest.raises(TimeoutError):
        await clock.wait_for(inner, 1.0)
    assert inner.cancelled()
    assert clock.now() == pytest.approx(1.2)


@virtual_test
async def test_advance_makes_due_timers_fire(clock: VirtualClock) -> None:
    fired: list[float] = []
    loop = clock.loop
    loop.call_at(0.5, lambda: fired.append(clock.now()))
    clock.advance(0.8)  # as if we computed for 0.8 s; the 0.5 s timer is now late
    await asyncio.sleep(0)  # our own wake-up is queued ahead of the now-due timer …
    await asyncio.sleep(0)  # … so it runs one iteration later
    assert fired == [0.8]
    with pytest.raises(VirtualTimeError):
        clock.advance(-1.0)


def test_same_deadline_order_is_reproducible() -> None:
    # asyncio leaves the order of same-instant timers undefined; on the virtual loop it must at least repeat.
    async def main() -> list[int]:
        clock = VirtualClock.current()
        order: list[int] = []
        for i in range(50):
            clock.loop.call_at(1.0 + (i % 3) * 0.5, order.append, i)
        await clock.sleep(3.0)
        return order

    first = run_virtual(main())
    assert sorted(first) == list(range(50))
    assert [i % 3 for i in first] == sorted(i % 3 for i in first)  # grouped by deadline
    assert run_virtual(main()) == first
    assert_stored("runtime.virtual_clock.same_deadline_order", first)


def test_virtual_clock_refuses_a_real_loop() -> None:
    async def main() -> None:
        VirtualClock.current()

    with pytest.raises(VirtualTimeError):
        asyncio.run(main())


def test_deadlock_is_reported_not_hung() -> None:
    async def main() -> None:
        await asyncio.get_running_loop().create_future()  # nothing will ever resolve it

    with pytest.raises(VirtualTimeError, match="deadlock"):
        run_virtual(main(), idle_timeout=0.01)


def test_executor_work_still_completes_on_virtual_loop() -> None:
    async def main() -> int:
        return await asyncio.get_running_loop().run_in_executor(None, sum, [1, 2, 3])

    assert run_virtual(main()) == 6


def test_paced_loop_never_runs_ahead_of_the_wall_clock() -> None:
    """pace=1: virtual time may lag the wall clock (a slow CPU) but never leads it; values stay exact."""
    import time as wall

    async def main() -> float:
        loop = asyncio.get_running_loop()
        await asyncio.sleep(0.05)
        return loop.time()

    start = wall.monotonic()
    assert run_virtual(main(), pace=1.0) == 0.05
    assert wall.monotonic() - start >= 0.05
