"""VirtualTimeLoop's own scheduling (float-key timer heap, lean handles, lean _run_once) against asyncio's.

The reference loop below is a VirtualTimeLoop running asyncio's stock call_at/call_later/call_soon/_run_once on a
heap of TimerHandles that order by (deadline, order set): the same scenario must give the same trace on both,
including the order of timers that share a deadline (first set, first run) and the pruning of cancelled timers.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import logging
import os
import random
import signal
import socket
from typing import Any

import pytest

from aet_rt.runtime import VirtualClock, VirtualTimeLoop, run_virtual

_SEQ = itertools.count()


class _FifoTimerHandle(asyncio.TimerHandle):
    """asyncio's TimerHandle, ordered by (deadline, creation order): the tie-break VirtualTimeLoop documents."""

    __slots__ = ("_seq",)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._seq = next(_SEQ)

    def __lt__(self, other: object) -> bool:
        assert isinstance(other, _FifoTimerHandle)
        return (self._when, self._seq) < (other._when, other._seq)


class _StockLoop(VirtualTimeLoop):
    """Virtual time, but asyncio's own scheduling code and TimerHandle heap (FIFO among equal deadlines)."""

    def call_at(self, when: Any, callback: Any, *args: Any, context: Any = None) -> asyncio.TimerHandle:
        # BaseEventLoop.call_at, step for step, with the FIFO handle
        if when is None:
            raise TypeError("when cannot be None")
        self._check_closed()  # type: ignore[attr-defined]
        timer = _FifoTimerHandle(when, callback, args, self, context)
        heapq.heappush(self._scheduled, timer)  # type: ignore[misc]
        timer._scheduled = True  # type: ignore[attr-defined]
        return timer

    call_later = asyncio.BaseEventLoop.call_later  # type: ignore[assignment]
    call_soon = asyncio.BaseEventLoop.call_soon  # type: ignore[assignment]
    _run_once = asyncio.BaseEventLoop._run_once  # type: ignore[attr-defined]

    def _pacing_wait(self, timeout: float) -> float:
        return 0.0

    def _jump_to_next_timer(self, timeout: float) -> None:
        scheduled: Any = self._scheduled
        self._virtual_now = max(self._virtual_now, scheduled[0].when() if scheduled else self._virtual_now + timeout)


def _trace_on(loop: asyncio.AbstractEventLoop, seed: int) -> list[Any]:
    """Many timers on few distinct deadlines, cancellations (enough to trigger the heap rebuild), call_soon."""
    rng = random.Random(seed)
    trace: list[Any] = []

    def fire(tag: int) -> None:
        trace.append((tag, loop.time()))
        if tag % 5 == 0:
            loop.call_soon(trace.append, ("soon", tag))
        if tag % 7 == 0:
            loop.call_later(rng.choice((0.0, 0.001, 0.002)), fire, tag + 1000)

    handles = [loop.call_at(rng.choice((0.001, 0.002, 0.003, 0.004)) * rng.randint(1, 3), fire, i) for i in range(400)]
    for h in rng.sample(handles, 300):  # > half of > 100 timers cancelled: asyncio rebuilds its heap
        h.cancel()

    async def main() -> None:
        await asyncio.sleep(0.05)

    loop.run_until_complete(main())
    return trace


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_same_trace_as_asyncios_own_scheduling(seed: int) -> None:
    ours, stock = VirtualTimeLoop(), _StockLoop()
    try:
        expected = _trace_on(stock, seed)
        got = _trace_on(ours, seed)
    finally:
        ours.close()
        stock.close()
    assert len(expected) > 100
    assert got == expected  # same callbacks, same instants, same order within each instant


def test_equal_deadlines_run_in_the_order_they_were_set() -> None:
    order: list[int] = []
    loop = VirtualTimeLoop()
    try:
        for i in range(20):
            loop.call_at(1.0, order.append, i)
        loop.call_at(0.5, order.append, -1)
        for i in range(20, 30):
            loop.call_later(1.0, order.append, i)  # 1.0 as well: time is 0
        loop.run_until_complete(asyncio.sleep(2.0))
    finally:
        loop.close()
    # asyncio's own heap of TimerHandles pops these 30 in an order set by the heap's shape, not 0..29
    assert order == [-1, *range(30)]


def test_an_unrelated_timer_does_not_reorder_timers_sharing_a_deadline() -> None:
    def run(extra: bool) -> list[str]:
        order: list[str] = []
        loop = VirtualTimeLoop()
        try:
            for i in range(12):
                loop.call_at(0.001 * (1 + i % 3), order.append, f"t{i}")
                if extra and i == 5:
                    loop.call_at(0.0015, lambda: None).cancel()
                    loop.call_at(0.0025, lambda: None)
            loop.run_until_complete(asyncio.sleep(0.01))
        finally:
            loop.close()
        return order

    assert run(extra=True) == run(extra=False)


def test_cancelled_timers_are_pruned_and_never_fire() -> None:
    loop = VirtualTimeLoop()
    fired: list[int] = []
    try:
        handles = [loop.call_at(1.0 + i * 1e-3, fired.append, i) for i in range(200)]
        for h in handles[:150]:
            h.cancel()
        assert loop._timer_cancelled_count == 150  # type: ignore[attr-defined]
        loop.run_until_complete(asyncio.sleep(0))
        # > 100 timers, > 50 % cancelled: the heap was rebuilt without them, like asyncio does.
        assert loop._timer_cancelled_count == 0  # type: ignore[attr-defined]
        assert len(loop._scheduled) == 50
        assert not any(h._scheduled for h in handles[:150])  # type: ignore[attr-defined]
        loop.run_until_complete(asyncio.sleep(2.0))
    finally:
        loop.close()
    assert fired == list(range(150, 200))


def test_cancelled_head_timer_is_dropped_and_time_does_not_jump_to_it() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        loop.call_at(1.0, lambda: None).cancel()
        await asyncio.sleep(2.0)
        return loop.time()

    assert run_virtual(main()) == 2.0


def test_handles_behave_like_asyncios() -> None:
    loop = VirtualTimeLoop(start=5.0)
    try:
        timer = loop.call_later(0.5, print, "x")
        soon = loop.call_soon(print, "y")
        assert isinstance(timer, asyncio.TimerHandle) and isinstance(soon, asyncio.Handle)
        assert timer.when() == 5.5 and not timer.cancelled()
        assert "when=5.5" in repr(timer) and "print" in repr(soon)
        soon.cancel()
        timer.cancel()
        assert soon.cancelled() and timer.cancelled()
        with pytest.raises(TypeError):
            loop.call_at(None, print)  # type: ignore[arg-type]
        with pytest.raises(TypeError):
            loop.call_at("1.5", print)  # type: ignore[arg-type]
        with pytest.raises(TypeError):
            loop.call_later(None, print)  # type: ignore[arg-type]
        assert loop.call_at(6, print).when() == 6  # ints are fine, as on asyncio
    finally:
        loop.close()
    with pytest.raises(RuntimeError, match="closed"):
        loop.call_at(1.0, print)
    with pytest.raises(RuntimeError, match="closed"):
        loop.call_soon(print)


def test_debug_mode_flags_a_callback_that_used_too_much_virtual_time(caplog: pytest.LogCaptureFixture) -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        clock = VirtualClock.current()
        loop.slow_callback_duration = 0.05
        loop.call_later(0.01, clock.advance, 0.2)
        await clock.sleep(1.0)
        return clock.now()

    with caplog.at_level(logging.WARNING, logger="asyncio"):
        assert run_virtual(main(), debug=True) == 1.0
    assert any("took 0.200 seconds" in r.getMessage() for r in caplog.records)


def test_real_fd_is_polled_while_time_keeps_jumping() -> None:
    """Data already waiting on a socket is seen at the first jump, not only when the loop runs out of timers."""

    async def main() -> tuple[bytes, float]:
        loop = asyncio.get_running_loop()
        a, b = socket.socketpair()
        got: asyncio.Future[bytes] = loop.create_future()
        try:
            loop.add_reader(a.fileno(), lambda: got.done() or got.set_result(a.recv(16)))
            b.send(b"ping")

            async def ticker() -> None:
                while True:
                    await asyncio.sleep(0.001)

            task = asyncio.ensure_future(ticker())
            data = await asyncio.wait_for(got, 1.0)
            at = loop.time()
            task.cancel()
            loop.remove_reader(a.fileno())
            return data, at
        finally:
            a.close()
            b.close()

    data, at = run_virtual(main())
    assert data == b"ping"
    assert at < 0.01  # within the first jumps, long before the 1 s timeout


def _signal_seen_at(sig: signal.Signals, *, replace_python_handler: bool) -> float:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        seen: asyncio.Future[float] = loop.create_future()
        loop.add_signal_handler(sig, lambda: seen.done() or seen.set_result(loop.time()))
        if replace_python_handler:
            signal.signal(sig, lambda signum, frame: None)  # someone else's no-op: the loop is not told
        try:
            loop.call_later(0.002, os.kill, os.getpid(), sig)

            async def ticker() -> None:
                while True:
                    await asyncio.sleep(0.001)

            task = asyncio.ensure_future(ticker())
            at = await asyncio.wait_for(seen, 1.0)
            task.cancel()
            return at
        finally:
            loop.remove_signal_handler(sig)

    return run_virtual(main())


def test_signal_handler_runs_while_time_keeps_jumping() -> None:
    assert 0.002 <= _signal_seen_at(signal.SIGUSR1, replace_python_handler=False) < 0.01


def test_signal_seen_even_if_its_python_handler_was_replaced() -> None:
    """The loop skips polling its self-pipe while nothing was seen writing to it, but not for ever."""
    assert 0.002 <= _signal_seen_at(signal.SIGUSR2, replace_python_handler=True) < 0.2  # within _POLL_EVERY jumps


def test_thread_wakeups_are_drained_while_time_keeps_jumping() -> None:
    async def main() -> int:
        loop = asyncio.get_running_loop()
        done = 0
        for _ in range(50):
            done += await loop.run_in_executor(None, int, "1")
            await asyncio.sleep(0.001)
        return done

    loop = VirtualTimeLoop()
    try:
        assert loop.run_until_complete(main()) == 50
        assert not loop._self_pipe_written or loop._unpolled_jumps == 0  # type: ignore[attr-defined]
    finally:
        loop.close()


def test_autojump_threshold_path_still_lands_on_deadlines() -> None:
    """With a real-time grace before each jump the loop goes through the selector, not the inlined jump."""
    loop = VirtualTimeLoop(autojump_threshold=0.0005)
    fired: list[float] = []
    try:
        for when in (0.003, 0.001, 0.002):
            loop.call_at(when, lambda: fired.append(loop.time()))
        loop.run_until_complete(asyncio.sleep(0.004))
        assert loop.time() == 0.004
    finally:
        loop.close()
    assert fired == [0.001, 0.002, 0.003]
