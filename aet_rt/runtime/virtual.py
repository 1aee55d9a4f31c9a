"""A virtual-time asyncio event loop ("autojump"): when nothing is ready, time jumps to the next timer.

``VirtualTimeLoop.time()`` returns virtual seconds. Its selector first polls real file descriptors without
blocking; if none is ready and a timer is pending, virtual time jumps to that timer's deadline instead of waiting.
So ``asyncio.sleep``, ``wait_for``, ``timeout``, ``call_at`` and all code built on them run on virtual time,
deterministically (the loop's own FIFO/heap order decides callback order) and as fast as the CPU allows.

Real file descriptors (pty, UDP) are still polled, but only between jumps (not on iterations that run ready
callbacks without moving time): data arriving from outside lands at an arbitrary virtual instant, so such tests are
not deterministic. Use in-memory links on virtual time. When no timer
is pending and nothing is ready, only a thread or process (executor, ``call_soon_threadsafe``) could still wake the
loop; it then waits for real, up to ``idle_timeout`` seconds, and raises ``VirtualTimeError`` (a deadlock).
"""

from __future__ import annotations

import asyncio
import selectors
import time
from collections.abc import Coroutine
from typing import Any, TypeVar

from aet_rt.runtime.errors import VirtualTimeError

T = TypeVar("T")


class _AutojumpSelector(selectors.DefaultSelector):
    """Selector that never blocks while a timer is pending: it tells the loop to jump instead."""

    def __init__(self, idle_timeout: float, autojump_threshold: float) -> None:
        super().__init__()
        self.loop: VirtualTimeLoop | None = None
        self._idle_timeout = idle_timeout
        self._threshold = autojump_threshold

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        if timeout == 0:
            # Callbacks are ready at this instant: real fds wait for the next jump (they land at an arbitrary
            # virtual instant anyway), which saves a poll on every loop iteration that does not move time.
            return []
        ready = super().select(0)
        if ready:
            return ready
        if timeout is None:
            ready = super().select(self._idle_timeout)
            if not ready:
                raise VirtualTimeError(
                    f"virtual loop deadlocked: no timer pending, nothing ready, no wake-up for {self._idle_timeout} s"
                )
            return ready
        if self._threshold > 0:
            # Give threads/processes a short real-time chance to answer before time jumps past them.
            ready = super().select(min(self._threshold, timeout))
            if ready:
                return ready
        assert self.loop is not None
        wait = self.loop._pacing_wait(timeout)
        if wait > 0:
            # Paced: hold virtual time back to the wall clock; real I/O (a signal's wake-up) may arrive meanwhile.
            ready = super().select(wait)
            if ready:
                return ready
        self.loop._jump_to_next_timer(timeout)
        return []


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """SelectorEventLoop on virtual time: see the module docstring."""

    def __init__(
        self,
        start: float = 0.0,
        *,
        idle_timeout: float = 10.0,
        autojump_threshold: float = 0.0,
        pace: float | None = None,
    ) -> None:
        self._virtual_now = float(start)
        # pace: virtual seconds per wall second at most (1.0 = "real time"); None = as fast as the CPU allows.
        # A paced loop still runs on virtual time, so it stays deterministic and never misses a tick: when the
        # CPU cannot keep up, the simulation simply runs slower than the wall clock.
        if pace is not None and not pace > 0:
            raise VirtualTimeError(f"pace must be > 0 virtual s per wall s, got {pace}")
        self._pace = pace
        self._wall_origin = time.monotonic()
        self._virtual_origin = self._virtual_now
        selector = _AutojumpSelector(idle_timeout, autojump_threshold)
        super().__init__(selector)
        selector.loop = self
        # Fixed, not the host's monotonic resolution: same inputs → same callback grouping on every machine.
        self._clock_resolution = 1e-9

    def time(self) -> float:
        return self._virtual_now

    def advance(self, dt: float) -> None:
        """Move virtual time forward by ``dt`` ≥ 0 now (timers that became due fire on the next iteration)."""
        if dt < 0:
            raise VirtualTimeError(f"virtual time cannot go backwards (advance({dt}))")
        self._virtual_now += dt

    def wall_elapsed(self) -> float | None:
        """Wall seconds since the loop was made, when it is paced (``None`` unpaced: the wall clock is irrelevant).

        With ``time() - start`` it tells how far a paced simulation lags the wall clock (the CPU could not keep up).
        """
        return None if self._pace is None else time.monotonic() - self._wall_origin

    def _pacing_wait(self, timeout: float) -> float:
        """Wall seconds to wait before jumping to the next timer (0 when unpaced or behind the wall clock)."""
        if self._pace is None:
            return 0.0
        scheduled: list[asyncio.TimerHandle] = self._scheduled  # type: ignore[attr-defined]
        target = scheduled[0].when() if scheduled else self._virtual_now + timeout
        due = self._wall_origin + (target - self._virtual_origin) / self._pace
        return max(0.0, due - time.monotonic())

    def _jump_to_next_timer(self, timeout: float) -> None:
        # Land exactly on the earliest timer's deadline (the loop has already dropped cancelled heads) rather
        # than on now + (when - now), which can miss it by an ulp.
        scheduled: list[asyncio.TimerHandle] = self._scheduled  # type: ignore[attr-defined]
        target = scheduled[0].when() if scheduled else self._virtual_now + timeout
        self._virtual_now = max(self._virtual_now, target)


def new_virtual_loop(start: float = 0.0) -> VirtualTimeLoop:
    """A fresh virtual-time loop starting at ``start`` seconds."""
    return VirtualTimeLoop(start)


def run_virtual(
    main: Coroutine[Any, Any, T],
    *,
    start: float = 0.0,
    idle_timeout: float = 10.0,
    debug: bool | None = None,
    pace: float | None = None,
) -> T:
    """Like ``asyncio.run`` but on a fresh ``VirtualTimeLoop`` whose time starts at ``start``.

    If the loop deadlocks, the tasks it strands are cancelled before the error propagates, so nothing is left
    pending behind the ``VirtualTimeError``.
    """
    def factory() -> VirtualTimeLoop:
        return VirtualTimeLoop(start, idle_timeout=idle_timeout, pace=pace)

    with asyncio.Runner(debug=debug, loop_factory=factory) as runner:
        try:
            return runner.run(main)
        except VirtualTimeError:
            loop = runner.get_loop()
            stranded = [t for t in asyncio.all_tasks(loop) if not t.done()]
            for task in stranded:
                task.cancel()
            loop.run_until_complete(asyncio.gather(*stranded, return_exceptions=True))
            raise
