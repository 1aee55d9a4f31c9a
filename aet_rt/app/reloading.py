"""SIGHUP: re-read the config file off the control loop, then apply what may change in flight at a tick boundary.

Reading and validating a file is work whose cost the file decides, so on the real clock it runs in a worker
thread and the loop only receives the finished plan. On the virtual clock it runs on the loop: it costs no
virtual time there (no tick can be late) and the run stays reproducible. One reload is read at a time; a SIGHUP
that arrives meanwhile is answered by one more read once the current one is done.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

from aet_rt.config.reload import ReloadPlan, plan_reload

if TYPE_CHECKING:
    from aet_rt.app.daemon import Daemon

Planner = Callable[..., ReloadPlan]


class Reloader:
    """The SIGHUP handler of one daemon: :meth:`request` from the loop; :meth:`close` when the run ends."""

    def __init__(self, daemon: Daemon, path: Path, extends_roots: Sequence[Path], loop: asyncio.AbstractEventLoop,
                 *, in_thread: bool, plan: Planner = plan_reload) -> None:
        self._daemon, self._path, self._roots, self._loop = daemon, path, tuple(extends_roots), loop
        self._plan = plan
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="aet-reload") if in_thread else None
        self._busy = False
        self._again = False

    def request(self) -> None:
        if self._busy:
            self._again = True
            self._daemon.log.write(f"reload of {self._path}: SIGHUP while the file is being read; read again after")
            return
        running = self._daemon.cfg
        if self._pool is None:
            self._finish(self._plan(running, self._path, self._roots))
            return
        self._busy = True
        future = self._loop.run_in_executor(self._pool, self._plan, running, self._path, self._roots)
        future.add_done_callback(self._done)

    def _done(self, future: asyncio.Future[ReloadPlan]) -> None:
        self._busy = False
        if future.cancelled():
            return
        exc = future.exception()
        if exc is not None:  # plan_reload turns a bad file into a refused plan: this is a bug, not bad input
            self._daemon.log.write(f"reload of {self._path}: failed ({type(exc).__name__}: {exc}); config unchanged")
        else:
            self._finish(future.result())
        if self._again:
            self._again = False
            self._loop.call_soon(self.request)  # after the apply just scheduled: the next read diffs against it

    def _finish(self, plan: ReloadPlan) -> None:
        for line in plan.explain().splitlines():
            self._daemon.log.write(line)
        if plan.accepted and plan.new is not None:
            self._loop.call_soon(self._daemon.apply_config, plan.new)  # ticks are loop callbacks: lands between two

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
