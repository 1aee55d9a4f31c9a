"""``aet-run`` end to end: --check, a virtual-clock run of the simulated vehicle, SIGTERM (the demo flight and its
determinism: tests/golden)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from aet_rt.app.main import main

ROOT = Path(__file__).resolve().parents[2]
SIM = str(ROOT / "configs" / "sim.yaml")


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


def _virtual_run(tmp_path: Path, name: str, seconds: float = 1.5) -> str:
    log = tmp_path / name
    assert main(["--config", SIM, "--virtual", "--duration", str(seconds), "--log", str(log)]) == 0
    return log.read_text(encoding="utf-8")


def test_virtual_run_holds_every_rate_and_stops_safely(tmp_path: Path) -> None:
    text = _virtual_run(tmp_path, "run.log")
    assert "device servo_bus: ready" in text and "devices_ready" in text
    status = [line for line in text.splitlines() if "ekf" in line and "Hz" in line]
    assert status, text
    last = status[-1]
    for task, hz in (("ekf", 1000), ("speed", 500), ("tension", 200), ("geometric", 100), ("position", 100)):
        assert f"{task} {hz}Hz" in last, last
    assert "imu 3/3 ok" in last
    assert "servos: speeds zeroed (confirmed)" in text


def test_sigterm_stops_a_real_time_run_cleanly() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "aet_rt.app.main", "--config", SIM, "--real-time"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT)
    assert proc.stdout is not None
    seen = []
    try:
        for line in proc.stdout:  # wait for the loops to run (first status line), then ask it to stop
            seen.append(line)
            if "ekf" in line and "Hz" in line:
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
