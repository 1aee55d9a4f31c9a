"""``aet-run`` and signals at awkward moments: before the loop's handlers exist, and after the loop is gone.

Each signal is raised at a controlled point (a hook around a start-up or shut-down step), never by timing.
In-process tests direct it at this thread (``pthread_kill``), so no other thread of the test runner can take it;
the subprocess test sends it to the whole process, as ``kill`` or systemd would.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import aet_rt.config
import aet_rt.runtime
from aet_rt.app.main import HANDLED_SIGNALS, main

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "configs" / "sim.yaml"


def _raise_here(sig: signal.Signals) -> None:
    signal.pthread_kill(threading.get_ident(), sig)


def _after(target: Any, name: str, monkeypatch: pytest.MonkeyPatch, then: Callable[[], None]) -> None:
    """Wrap ``target.name`` so that ``then`` runs right after it returns."""
    original = getattr(target, name)

    def hooked(*args: Any, **kwargs: Any) -> Any:
        result = original(*args, **kwargs)
        then()
        return result

    monkeypatch.setattr(target, name, hooked)


def _run(tmp_path: Path, config: Path = SIM) -> tuple[int, str]:
    log = tmp_path / "run.log"
    code = main(["--config", str(config), "--virtual", "--duration", "0.3", "--log", str(log)])
    return code, log.read_text(encoding="utf-8")


def test_sighup_during_start_up_reloads_once_the_daemon_handles_it(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    config = tmp_path / "live.yaml"
    config.write_text(f"extends: {SIM}\n", encoding="utf-8")

    def edit_then_hup() -> None:  # the operator edits a gain and sends SIGHUP while aet-run is still starting
        config.write_text(f"extends: {SIM}\nfailsafes:\n  task_overruns:\n    count: 7\n", encoding="utf-8")
        _raise_here(signal.SIGHUP)

    _after(aet_rt.config, "load_config", monkeypatch, edit_then_hup)
    code, text = _run(tmp_path, config)
    assert code == 0, text
    assert "SIGHUP arrived during start-up; handled now" in text
    assert f"reload of {config}: accepted, 1 change(s)" in text and "reload applied" in text
    assert "servos: speeds zeroed (confirmed)" in text
    assert not signal.sigpending() & set(HANDLED_SIGNALS)
    assert not signal.pthread_sigmask(signal.SIG_BLOCK, []) & set(HANDLED_SIGNALS)  # the caller's mask is back


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_stop_signal_during_start_up_is_a_clean_stop(sig: signal.Signals, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    _after(aet_rt.config, "load_config", monkeypatch, lambda: _raise_here(sig))
    code, text = _run(tmp_path)
    assert code == 0, text
    assert f"{sig.name} arrived during start-up; handled now" in text
    assert f"stop requested: {sig.name}" in text and "servos: speeds zeroed" in text


def test_signal_after_the_loop_has_ended_is_reported_not_fatal(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    _after(aet_rt.runtime, "run_virtual", monkeypatch, lambda: _raise_here(signal.SIGHUP))
    code, text = _run(tmp_path)
    assert code == 0, text
    assert "SIGHUP after the run had ended: nothing to do" in capsys.readouterr().err
    assert not signal.sigpending() & set(HANDLED_SIGNALS)


def test_sigterm_to_the_process_during_start_up_exits_zero(tmp_path: Path) -> None:
    """The whole process gets SIGTERM before the event loop exists: without the early block it would die of it."""
    log = tmp_path / "run.log"
    script = (
        "import os, signal, sys\n"
        "import aet_rt.config as c\n"
        "load = c.load_config\n"
        "def hooked(*a, **k):\n"
        "    cfg = load(*a, **k)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    return cfg\n"
        "c.load_config = hooked\n"
        "from aet_rt.app.main import main\n"
        f"sys.exit(main(['--config', {str(SIM)!r}, '--virtual', '--duration', '5', '--log', {str(log)!r}]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=120, check=False)
    text = log.read_text(encoding="utf-8") if log.exists() else ""
    assert proc.returncode == 0, proc.stderr + text
    assert "SIGTERM arrived during start-up; handled now" in text and "stop requested: SIGTERM" in text
