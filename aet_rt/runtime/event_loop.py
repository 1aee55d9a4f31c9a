"""The event loop of a real-clock ``aet-run`` (the vehicle, or against aet-hil): uvloop if installed, else asyncio's.

uvloop (libuv, compiled) runs the same protocol/transport/``add_reader`` API with a far cheaper loop iteration and
I/O callback path; on a real-clock run the runtime spends a large share of its CPU there (1 kHz timerfd wake-ups,
~3 k device reads a second). The virtual clock keeps ``VirtualTimeLoop`` (asyncio's selector loop on virtual time):
its determinism rests on asyncio's exact scheduling order.

Two properties of uvloop the runtime relies on being harmless, both also true of asyncio's selector loop: timers
(``call_at``, ``asyncio.timeout``) have whole-millisecond resolution — the 1 kHz master tick is a timerfd read
through ``add_reader`` for exactly that reason — and ``loop.time()`` is CLOCK_MONOTONIC in whole milliseconds, so a
deadline computed from ``RealClock.now()`` fires at most 1 ms off (only reply time-outs are set that way).
The runtime stamps every arrival with ``RealClock`` (CLOCK_MONOTONIC, ns), never with ``loop.time()``.

``aet-hil`` stays on asyncio's loop: its emulators take the bus's wire timing (return delay, bytes at the baud,
tens of µs) from ``loop.time()``, which uvloop would quantise to whole ms, and uvloop runs a timer due in under
0.5 ms at once, i.e. a reply would leave early.
"""

from __future__ import annotations

import asyncio
import enum
import importlib
import sys
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any, TypeVar

from aet_rt.runtime.errors import RuntimeLayerError

T = TypeVar("T")


class EventLoopKind(enum.Enum):
    AUTO = "auto"  # uvloop if it can be imported, else asyncio
    UVLOOP = "uvloop"
    ASYNCIO = "asyncio"


class EventLoopUnavailable(RuntimeLayerError):
    """The event loop asked for cannot be used here (e.g. ``uvloop`` is not installed)."""


@dataclass(frozen=True)
class RealLoopChoice:
    """Which loop a real-clock run uses, and the line that says so in the log."""

    factory: Callable[[], asyncio.AbstractEventLoop]
    description: str


def choose_real_loop(kind: EventLoopKind | str = EventLoopKind.AUTO) -> RealLoopChoice:
    try:
        kind = EventLoopKind(kind)
    except ValueError:
        choices = ", ".join(k.value for k in EventLoopKind)
        raise EventLoopUnavailable(f"unknown event loop {kind!r} (choose one of: {choices})") from None
    if kind is EventLoopKind.ASYNCIO:
        return _asyncio_choice("asked for")
    uvloop = _import_uvloop()
    if isinstance(uvloop, str):
        if kind is EventLoopKind.UVLOOP:
            raise EventLoopUnavailable(f"event loop 'uvloop' asked for but unavailable: {uvloop}")
        return _asyncio_choice(f"uvloop unavailable: {uvloop}")
    new_loop: Callable[[], asyncio.AbstractEventLoop] = uvloop.new_event_loop
    return RealLoopChoice(new_loop, f"uvloop {getattr(uvloop, '__version__', '?')}")


def run_real(main: Coroutine[Any, Any, T], choice: RealLoopChoice) -> T:
    """``asyncio.run(main)`` on a loop made by ``choice`` (Python 3.11's ``asyncio.run`` takes no loop factory)."""
    with asyncio.Runner(loop_factory=choice.factory) as runner:
        return runner.run(main)


def _asyncio_choice(why: str) -> RealLoopChoice:
    return RealLoopChoice(asyncio.SelectorEventLoop, f"asyncio SelectorEventLoop ({why})")


def _import_uvloop() -> Any:
    """The uvloop module, or the reason it cannot be used (a string)."""
    if sys.platform == "win32":
        return "not on Windows"
    try:
        return importlib.import_module("uvloop")
    except ImportError as exc:
        return f"{exc} (pip install uvloop)"
