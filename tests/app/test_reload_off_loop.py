"""SIGHUP reload: the file is read and validated in a worker thread; the loop keeps its ticks meanwhile."""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path

from aet_rt.app.reloading import Reloader
from aet_rt.config import AetConfig, load_config
from aet_rt.config.reload import ReloadPlan, plan_reload

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "configs" / "sim.yaml"


class _Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def write(self, text: str) -> None:
        self.lines.append(text)


class _Daemon:
    def __init__(self, cfg: AetConfig) -> None:
        self.cfg = cfg
        self.log = _Log()
        self.applied = asyncio.Event()

    def apply_config(self, cfg: AetConfig) -> None:
        self.cfg = cfg
        self.applied.set()


def _config(tmp_path: Path, count: int) -> Path:
    path = tmp_path / "live.yaml"
    path.write_text(f"extends: {SIM}\nfailsafes:\n  task_overruns:\n    count: {count}\n", encoding="utf-8")
    return path


def test_the_loop_turns_while_the_file_is_read(tmp_path: Path) -> None:
    path = _config(tmp_path, 7)
    release = threading.Event()
    reads: list[str] = []

    def slow_plan(running: AetConfig, p: Path, roots: tuple[Path, ...]) -> ReloadPlan:
        reads.append(threading.current_thread().name)
        release.wait(60)  # held until the loop has shown it keeps running (a guard, not a timing)
        return plan_reload(running, p, roots)

    async def scenario() -> tuple[int, _Daemon]:
        daemon = _Daemon(load_config(SIM))
        reloader = Reloader(daemon, path, (), asyncio.get_running_loop(), in_thread=True, plan=slow_plan)
        reloader.request()
        turns = 0
        for _ in range(200):  # loop iterations: each one is where a tick would run
            await asyncio.sleep(0)
            turns += 1
        pending = not daemon.applied.is_set()
        release.set()
        await asyncio.wait_for(daemon.applied.wait(), 60)
        reloader.close()
        return turns if pending else -1, daemon

    turns, daemon = asyncio.run(scenario())
    assert turns == 200  # every turn ran with the reload still being read
    assert reads and reads[0].startswith("aet-reload")
    assert daemon.cfg.failsafes.task_overruns.count == 7
    assert any("accepted, 1 change(s)" in line for line in daemon.log.lines)


def test_a_sighup_during_a_read_reads_again_after_it(tmp_path: Path) -> None:
    path = _config(tmp_path, 7)
    release = threading.Event()

    def slow_plan(running: AetConfig, p: Path, roots: tuple[Path, ...]) -> ReloadPlan:
        release.wait(60)
        return plan_reload(running, p, roots)

    async def scenario() -> _Daemon:
        daemon = _Daemon(load_config(SIM))
        reloader = Reloader(daemon, path, (), asyncio.get_running_loop(), in_thread=True, plan=slow_plan)
        reloader.request()
        _config(tmp_path, 9)  # edited again, and a second SIGHUP, while the first read is still going
        reloader.request()
        release.set()
        while daemon.cfg.failsafes.task_overruns.count != 9:
            daemon.applied.clear()
            await asyncio.wait_for(daemon.applied.wait(), 60)
        reloader.close()
        return daemon

    daemon = asyncio.run(scenario())
    assert any("SIGHUP while the file is being read; read again after" in line for line in daemon.log.lines)


def test_on_virtual_time_the_read_is_inline(tmp_path: Path) -> None:
    async def scenario() -> _Daemon:
        daemon = _Daemon(load_config(SIM))
        Reloader(daemon, _config(tmp_path, 5), (), asyncio.get_running_loop(), in_thread=False).request()
        await asyncio.sleep(0)  # the apply lands at the next loop turn (a tick boundary)
        return daemon

    assert asyncio.run(scenario()).cfg.failsafes.task_overruns.count == 5
