"""Test helpers for virtual time: ``run_virtual`` and the ``virtual_test`` decorator.

    @virtual_test
    async def test_something(clock: VirtualClock) -> None:
        await clock.sleep(5.0)          # takes no real time
        assert clock.now() == 5.0

Other helpers (fixtures of transports, devices, sims) can import ``run_virtual`` / ``VirtualClock`` from here.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

from aet_rt.runtime.clock import VirtualClock
from aet_rt.runtime.virtual import VirtualTimeLoop, run_virtual

__all__ = ["VirtualClock", "VirtualTimeLoop", "run_virtual", "virtual_test"]

T = TypeVar("T")


def virtual_test(fn: Callable[..., Coroutine[Any, Any, T]] | None = None, *, start: float = 0.0) -> Any:
    """Turn ``async def test(clock, *fixtures)`` into a sync test run on a fresh virtual loop."""

    def wrap(f: Callable[..., Coroutine[Any, Any, T]]) -> Callable[..., T]:
        @functools.wraps(f)
        def runner(*args: Any, **kwargs: Any) -> T:
            async def main() -> T:
                return await f(VirtualClock.current(), *args, **kwargs)

            return run_virtual(main(), start=start)

        # Hide the ``clock`` parameter from pytest's fixture lookup.
        sig = inspect.signature(f)
        runner.__signature__ = sig.replace(parameters=list(sig.parameters.values())[1:])  # type: ignore[attr-defined]
        return runner

    return wrap(fn) if fn is not None else wrap
