"""``aet-run`` end to end: --check, a virtual-clock run of the simulated vehicle, SIGTERM (the demo flight and its
determinism: tests/golden)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from aet_rt.app.main import main

ROOT = Path(__file__).resolve().parents[2]
SIM = str(ROOT / "configs" / "sim.yaml")
STATUS = re.compile(r"^\[\s*[0-9.]+s\] [A-Z_]+/[A-Z_]+  alt ")  # the status line a person reads


def test_check_accepts_the_shipped_configs(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--config", SIM, "--check"]) == 0
    out = capsys.readouterr().out
    assert "servo" in out and "ekf" in out


def test_check_refuses_an_over_budget_config_with_the_reason(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "slow.yaml"
    bad.write_text(f"extends: {SIM}\ndevices:\n  servo_bus:\n    baud: 500000\n", encoding="utf-8")
    assert main(["--config", str(bad), "--check"]) == 1
    assert "servo" in capsys.readouterr().err


def test_run_refuses_a_bad_config_and_a_vehicle_only_file(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"extends: {SIM}\nloops:\n  ekf: {{rate_hz: 333, budget_us: 100}}\n", encoding="utf-8")
    assert main(["--config", str(bad), "--duration", "1"]) == 2
    assert "refused" in capsys.readouterr().err
    assert main(["--config", str(ROOT / "configs" / "vehicle.yaml"), "--duration", "1"]) == 2
    assert "no devices" in capsys.readouterr().err


def _virtual_run(tmp_path: Path, name: str, seconds: float = 1.5, *extra: str) -> str:
    log = tmp_path / name
    assert main(["--config", SIM, "--virtual", "--duration", str(seconds), *extra, "--log", str(log)]) == 0
    return log.read_text(encoding="utf-8")


def test_virtual_run_holds_every_rate_and_stops_safely(tmp_path: Path) -> None:
    text = _virtual_run(tmp_path, "run.log", 1.5, "--verbose")
    assert "device servo_bus: ready" in text and "devices_ready" in text
    lines = text.splitlines()
    tables = [i for i, line in enumerate(lines) if "] tasks " in line]
    assert tables, text
    last = lines[tables[-1]]
    for task, hz in (("ekf", 1000), ("speed", 500), ("tension", 200), ("geometric", 100), ("position", 100)):
        assert f"{task} {hz}Hz" in last, last
    assert all(STATUS.match(lines[i - 1]) for i in tables), lines  # each table under its status line
    assert "servos: speeds zeroed (confirmed)" in text


def test_the_default_status_line_is_for_a_person_and_fits_120_columns(tmp_path: Path) -> None:
    lines = _virtual_run(tmp_path, "brief.log", 2.0).splitlines()
    status = [line for line in lines if STATUS.match(line)]
    assert len(status) == 2, lines
    assert not any("] tasks " in line or "Hz" in line for line in lines)  # the table only with --verbose
    for line in status:
        assert len(line) <= 120, line
        assert line.split("] ", 1)[1].startswith("IDLE/OFF  alt  0.00 m  pos +0.00 +0.00  arm α  0°  0°  0°  bat ")
        assert line.endswith("V  devices ok") and "nan" not in line.lower(), line


def test_sigterm_stops_a_real_time_run_cleanly() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "aet_rt.app.main", "--config", SIM, "--real-time"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT)
    assert proc.stdout is not None
    seen = []
    try:
        for line in proc.stdout:  # wait for the loops to run (first status line), then ask it to stop
            seen.append(line)
            if STATUS.match(line):
                proc.send_signal(signal.SIGTERM)
                break
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = "".join(seen) + rest
    assert proc.returncode == 0, text
    assert "stop requested: SIGTERM" in text and "servos: speeds zeroed" in text


def test_an_event_loop_asked_for_a_simulated_run_is_noted_not_silently_ignored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "sim.log"
    assert main(["--config", SIM, "--virtual", "--duration", "0.2", "--event-loop", "uvloop", "--log", str(log)]) == 0
    assert "--event-loop uvloop applies to real-clock runs" in capsys.readouterr().err
    assert "virtual clock" in log.read_text(encoding="utf-8")


def test_logging_status_verbose_asks_for_the_table_too_and_reloads_in_flight(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from aet_rt.config.reload import ChangeKind, classify

    config = tmp_path / "verbose.yaml"
    config.write_text(f"extends: {SIM}\nlogging:\n  status: verbose\n", encoding="utf-8")
    log = tmp_path / "verbose.log"
    assert main(["--config", str(config), "--virtual", "--duration", "1.1", "--log", str(log)]) == 0
    lines = log.read_text(encoding="utf-8").splitlines()
    assert sum("] tasks ekf 1000Hz" in line for line in lines) == 1, lines
    assert classify("logging.status")[0] is ChangeKind.IN_FLIGHT
    config.write_text(f"extends: {SIM}\nlogging:\n  status: loud\n", encoding="utf-8")
    assert main(["--config", str(config), "--check"]) != 0
    assert "logging.status" in capsys.readouterr().err
