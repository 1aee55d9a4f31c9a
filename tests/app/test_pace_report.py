"""A paced (``--real-time``) simulation that cannot keep up says so in its status line, once with the reason."""

from __future__ import annotations

from pathlib import Path

import pytest

from aet_rt.app.main import main
from aet_rt.app.status import SLOW_SIM_NOTE, PaceMeter
from aet_rt.runtime.virtual import VirtualTimeLoop

SIM = str(Path(__file__).resolve().parents[2] / "configs" / "sim.yaml")


def test_pace_meter_reports_each_window_and_stays_quiet_while_keeping_up() -> None:
    meter = PaceMeter(0.0, 0.0)
    assert meter.window(1.0, 1.01) == pytest.approx(1 / 1.01)
    assert meter.suffix(meter.window(2.0, 2.0)) == ""  # a window with no wall time passing: no figure
    assert meter.suffix(meter.window(3.0, 4.0)) == " || sim 0.50× real time (CPU-bound)"
    assert meter.suffix(meter.window(4.0, 5.0)) == ""  # caught up again
    assert meter.suffix(None) == ""


def test_unpaced_loop_has_no_wall_clock_to_report() -> None:
    loop = VirtualTimeLoop()
    try:
        assert loop.wall_elapsed() is None
    finally:
        loop.close()


def test_a_slow_paced_run_is_reported_in_the_status_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # As if the machine ran the stack at a third of real time: each simulated second took three wall seconds.
    monkeypatch.setattr(VirtualTimeLoop, "wall_elapsed", lambda self: 3.0 * self.time())
    log = tmp_path / "paced.log"
    assert main(["--config", SIM, "--real-time", "--duration", "1.1", "--log", str(log)]) == 0
    text = log.read_text(encoding="utf-8")
    assert text.count(SLOW_SIM_NOTE) == 1
    status = [line for line in text.splitlines() if " alt " in line]
    assert status and all(line.endswith("|| sim 0.33× real time (CPU-bound)") for line in status), status


def test_a_virtual_run_says_nothing_about_the_wall_clock(tmp_path: Path) -> None:
    log = tmp_path / "virtual.log"
    assert main(["--config", SIM, "--virtual", "--duration", "1.1", "--log", str(log)]) == 0
    text = log.read_text(encoding="utf-8")
    assert "real time" not in text and SLOW_SIM_NOTE not in text
