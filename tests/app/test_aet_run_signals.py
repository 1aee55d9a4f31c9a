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


def _before(target: Any, name: str, monkeypatch: pytest.MonkeyPatch, first: Callable[[], None]) -> None:
    """Wrap ``target.name`` so that ``first`` runs right before it."""
    original = getattr(target, name)

    def hooked(*args: Any, **kwargs: Any) -> Any:
        first()
        return original(*args, **kwargs)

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
    """After the config is read and before the loop's handlers exist (reading itself: tests below)."""
    _before(aet_rt.runtime, "run_virtual", monkeypatch, lambda: _raise_here(sig))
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
        "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM, signal.SIGHUP})\n"  # as main's
        "import aet_rt.runtime as r\n"  # first line: threads this import starts must not take the signal
        "run = r.run_virtual\n"
        "def hooked(*a, **k):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    return run(*a, **k)\n"
        "r.run_virtual = hooked\n"
        "from aet_rt.app.main import main\n"
        f"sys.exit(main(['--config', {str(SIM)!r}, '--virtual', '--duration', '5', '--log', {str(log)!r}]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=120, check=False)
    text = log.read_text(encoding="utf-8") if log.exists() else ""
    assert proc.returncode == 0, proc.stderr + text
    assert "SIGTERM arrived during start-up; handled now" in text and "stop requested: SIGTERM" in text


SLOW_LOADER = (
    "import signal, sys\n"
    "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM, signal.SIGHUP})\n"
    "import aet_rt.config.yamlsrc as y\n"
    "def slow(path):\n"  # a config that takes as long as it likes to read (pure Python, as PyYAML is)
    "    print('reading', flush=True)\n"
    "    while True:\n"
    "        pass\n"
    "y._load_one = slow\n"
    "from aet_rt.app.main import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
@pytest.mark.parametrize("check", [True, False])
def test_stop_signal_while_the_config_is_read_ends_start_up(sig: signal.Signals, code: int, check: bool,
                                                              tmp_path: Path) -> None:
    """A config that never finishes loading (a hostile file) no longer makes aet-run deaf to SIGTERM."""
    argv = ["--config", str(SIM), *(["--check"] if check else ["--virtual", "--log", str(tmp_path / "l")])]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with subprocess.Popen([sys.executable, "-c", SLOW_LOADER, *argv], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT) as proc:
        assert proc.stdout is not None and proc.stdout.readline() == "reading\n"
        proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=60)  # a guard against a hang, not a speed assert
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert proc.returncode == code, err
    assert f"aet-run: {sig.name} while reading {SIM}: stopped before start-up (nothing was opened)" in err
    assert "Traceback" not in err
