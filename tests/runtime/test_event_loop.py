"""The real-clock event loop choice (uvloop or asyncio's) and the scheduler's timerfd tick on each loop."""

from __future__ import annotations

import asyncio
import importlib
import signal
from typing import Any

import pytest

from aet_rt.runtime import RealClock, Scheduler, TaskSpec, TimerfdTick
from aet_rt.runtime.event_loop import EventLoopKind, EventLoopUnavailable, choose_real_loop, run_real
from tests.external import require_module

uvloop = require_module("uvloop")


def _without_uvloop(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = importlib.import_module

    def refuse(name: str, *args: Any) -> Any:
        if name == "uvloop":
            raise ImportError("No module named 'uvloop'")
        return real_import(name, *args)

    monkeypatch.setattr(importlib, "import_module", refuse)


def test_auto_takes_uvloop_when_installed_and_says_which() -> None:
    choice = choose_real_loop("auto")
    assert choice.factory is uvloop.new_event_loop
    assert choice.description.startswith("uvloop ")
    assert choose_real_loop(EventLoopKind.UVLOOP).factory is uvloop.new_event_loop


def test_asyncio_when_asked_or_when_uvloop_is_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    assert choose_real_loop("asyncio").factory is asyncio.SelectorEventLoop
    _without_uvloop(monkeypatch)
    choice = choose_real_loop("auto")
    assert choice.factory is asyncio.SelectorEventLoop
    assert "uvloop unavailable" in choice.description and "pip install uvloop" in choice.description


def test_uvloop_asked_for_but_missing_or_an_unknown_loop_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(EventLoopUnavailable, match="choose one of: auto, uvloop, asyncio"):
        choose_real_loop("trio")
    _without_uvloop(monkeypatch)
    with pytest.raises(EventLoopUnavailable, match="'uvloop' asked for but unavailable"):
        choose_real_loop("uvloop")


@pytest.mark.parametrize("kind", ["uvloop", "asyncio"])
def test_scheduler_on_a_timerfd_accounts_every_tick_on_either_loop(kind: str) -> None:
    runs: list[int] = []
    spec = TaskSpec(name="ekf", rate_hz=500, budget_us=1000, fn=lambda ctx: runs.append(ctx.tick))

    async def main() -> tuple[str, int, int, int]:
        sched = Scheduler([spec], RealClock())
        assert isinstance(sched._tick, TimerfdTick)
        snap = await sched.run(duration=0.1)
        ekf = snap.task("ekf")
        return type(asyncio.get_running_loop()).__module__, snap.ticks + snap.skipped_ticks, ekf.runs, ekf.skips

    module, ticks, ekf_runs, ekf_skips = run_real(main(), choose_real_loop(kind))
    assert module.startswith(kind)
    assert ticks == 50
    assert ekf_runs == len(runs) and ekf_runs + ekf_skips == 50


def test_a_blocked_signal_reaches_a_uvloop_handler_once_unblocked() -> None:
    """aet-run blocks SIGHUP/SIGINT/SIGTERM until its handlers are in place, then unblocks them (app/main.py)."""

    async def main() -> str:
        loop = asyncio.get_running_loop()
        got: asyncio.Future[str] = loop.create_future()
        loop.add_signal_handler(signal.SIGHUP, got.set_result, "SIGHUP")
        try:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGHUP})
            signal.raise_signal(signal.SIGHUP)  # pending while blocked
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGHUP})
            return await asyncio.wait_for(got, 10.0)
        finally:
            loop.remove_signal_handler(signal.SIGHUP)

    assert run_real(main(), choose_real_loop("uvloop")) == "SIGHUP"
