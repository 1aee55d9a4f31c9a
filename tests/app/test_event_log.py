"""The event log off the control loop: a stalled output does not stop the ticks, a full queue drops and counts, a
failed disk stops the log and nothing else, the ``logging:`` config is honoured, a symlinked log file is refused."""

from __future__ import annotations

import errno
import io
import os
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from aet_rt.app.daemon import Daemon, EventLog
from aet_rt.app.logwriter import LogWriter
from aet_rt.app.main import main
from aet_rt.app.simulated import SimulatedVehicle, start_simulated_vehicle
from aet_rt.config import AetConfig, load_config
from aet_rt.control.modes import ArmMode, Event, EventKind
from aet_rt.runtime import RealClock, VirtualClock, run_virtual

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "configs" / "sim.yaml"
HANG_GUARD_S = 10.0  # real seconds a stalled write waits for its release; only an old, blocking log reaches it


class StalledOutput(io.StringIO):
    """A stdout pipe nobody reads: every write blocks until ``release`` is set."""

    def __init__(self) -> None:
        super().__init__()
        self.release = threading.Event()
        self.blocked = threading.Event()  # a write is waiting right now

    def write(self, text: str) -> int:
        if not self.release.is_set():
            self.blocked.set()
            if not self.release.wait(HANG_GUARD_S):
                self.release.set()  # a log that blocked the loop: let it go on, the test fails on `blocked`
            self.blocked.clear()
        return super().write(text)


class FullDisk(io.StringIO):
    """A file whose disk fills after ``room`` writes: then every write raises ENOSPC."""

    def __init__(self, room: int) -> None:
        super().__init__()
        self.room = room

    def write(self, text: str) -> int:
        if self.room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= 1
        return super().write(text)


def _config(tmp_path: Path, logging: str) -> AetConfig:
    path = tmp_path / "c.yaml"
    path.write_text(f"extends: {SIM}\nlogging:\n{logging}", encoding="utf-8")
    return load_config(path)


def _fly(cfg: AetConfig, out: io.StringIO, scenario: Callable[[Daemon, VirtualClock, SimulatedVehicle], object],
         seconds: float = 2.5) -> Daemon:
    """The simulated vehicle on the virtual clock with ``scenario`` as its mission."""
    holder: dict[str, SimulatedVehicle] = {}

    async def run() -> Daemon:
        clock = VirtualClock.current()

        async def sim(c):  # type: ignore[no-untyped-def]
            holder["vehicle"] = await start_simulated_vehicle(c, seed=5)
            return holder["vehicle"].stop

        async def mission(d: Daemon) -> None:
            await scenario(d, clock, holder["vehicle"])  # type: ignore[misc]

        daemon = Daemon(cfg, clock, out, sim_factory=sim, mission=mission)
        await daemon.run(seconds)
        return daemon

    return run_virtual(run())


def test_an_output_that_blocks_does_not_stop_the_ticks(tmp_path: Path) -> None:
    out = StalledOutput()
    seen: dict[str, object] = {}

    async def scenario(d: Daemon, clock: VirtualClock, _: SimulatedVehicle) -> None:
        await clock.sleep(2.0)
        assert d.scheduler is not None
        seen["blocked"] = out.blocked.is_set()  # the writer still waits in write(), and we got here anyway
        seen["speed_runs"] = d.scheduler.snapshot().task("speed").runs
        out.release.set()

    daemon = _fly(load_config(SIM), out, scenario)
    assert seen["blocked"] is True
    assert seen["speed_runs"] >= 900  # 500 Hz for 2 s
    text = out.getvalue()
    assert "device servo_bus: ready" in text and "servos: speeds zeroed" in text  # every line, after the release
    assert text.count("\n") == daemon.log.lines and daemon.log.dropped == 0


def test_a_full_queue_drops_and_counts_then_says_so(tmp_path: Path) -> None:
    out = StalledOutput()
    cfg = _config(tmp_path, "  queue_lines: 16\n  status_period_s: 0.05\n")

    async def scenario(d: Daemon, clock: VirtualClock, _: SimulatedVehicle) -> None:
        await clock.sleep(2.0)  # 40 status lines against a queue of 16
        out.release.set()

    daemon = _fly(cfg, out, scenario)
    assert daemon.log.dropped > 0
    text = out.getvalue()
    notes = [line for line in text.splitlines() if line.endswith("log lines dropped")]
    assert sum(int(n.split("] ")[1].split()[0]) for n in notes) == daemon.log.dropped
    assert text.count("\n") == daemon.log.lines - daemon.log.dropped + len(notes)


def test_a_full_disk_stops_the_log_once_and_the_failsafes_go_on(capsys: pytest.CaptureFixture[str]) -> None:
    out = FullDisk(room=3)  # the disk fills during start-up, long before the fault

    async def scenario(d: Daemon, clock: VirtualClock, vehicle: SimulatedVehicle) -> None:
        await clock.sleep(0.3)
        d.handle(Event(EventKind.ARM_ACTIVE, "test", clock.now()))
        await clock.sleep(0.7)
        vehicle.devices.servo(3).faults.unplugged = True  # the failsafe monitor must still relax the arm

    daemon = _fly(load_config(SIM), out, scenario)
    assert daemon.modes.arm is ArmMode.RELAX
    assert daemon.log.failure is not None and "ENOSPC" in daemon.log.failure
    err = capsys.readouterr().err
    assert err.count("log write failed (ENOSPC: No space left on device): logging stopped; flight and "
                     "failsafes go on") == 1


def test_a_log_file_is_fsynced_at_its_cadence_and_complete_after_flush(tmp_path: Path) -> None:
    synced: list[int] = []
    ticks = iter(range(1000))
    path = tmp_path / "run.log"
    with path.open("w", encoding="utf-8") as out:
        writer = LogWriter(out, now=lambda: float(next(ticks)), fsync_period_s=0.5, sync=synced.append)
        log = EventLog(out, RealClock(), origin=0.0, writer=writer)
        for i in range(50):
            log.write(f"line {i}")
        log.flush()
        assert synced and all(fd == out.fileno() for fd in synced)
        assert writer.written == 50
    assert [line.split("] ")[1] for line in path.read_text().splitlines()] == [f"line {i}" for i in range(50)]


def test_lines_below_the_configured_level_are_not_logged(tmp_path: Path) -> None:
    log = EventLog(io.StringIO(), RealClock(), origin=0.0, level="WARNING")
    log.write("status: fine")
    log.write("refused takeoff: not armed", "WARNING")
    log.flush()
    assert isinstance(log.out, io.StringIO)
    assert log.out.getvalue().endswith("] refused takeoff: not armed\n") and log.lines == 1


def test_logging_file_and_level_of_the_config_are_honoured(tmp_path: Path) -> None:
    log = tmp_path / "from-config.log"
    config = tmp_path / "c.yaml"
    config.write_text(f"extends: {SIM}\nlogging:\n  file: {log}\n  level: WARNING\n", encoding="utf-8")
    assert main(["--config", str(config), "--virtual", "--duration", "1.5"]) == 0
    text = log.read_text(encoding="utf-8")
    assert "servos: speeds zeroed" not in text and " ekf " not in text  # INFO: below the level
    config.write_text(f"extends: {SIM}\nlogging:\n  file: {log}\n", encoding="utf-8")
    assert main(["--config", str(config), "--virtual", "--duration", "1.5"]) == 0
    assert "servos: speeds zeroed (confirmed)" in log.read_text(encoding="utf-8")


def test_a_log_path_that_is_a_symlink_is_refused_unless_allowed(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    link = tmp_path / "run.log"
    link.symlink_to(victim)
    assert main(["--config", str(SIM), "--virtual", "--duration", "0.5", "--log", str(link)]) == 2
    assert f"is a symlink (to {victim}): refused" in capsys.readouterr().err
    assert victim.read_text() == "precious\n"
    config = tmp_path / "c.yaml"
    config.write_text(f"extends: {SIM}\nlogging:\n  follow_symlinks: true\n", encoding="utf-8")
    assert main(["--config", str(config), "--virtual", "--duration", "0.5", "--log", str(link)]) == 0
    assert "aet-run:" in victim.read_text()
