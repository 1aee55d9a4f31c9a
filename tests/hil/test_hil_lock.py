"""One aet-hil per served path: the lock file beside each symlink (in-process; flock is per open file, so a
second lock_path in this process stands for a second aet-hil)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from aet_rt.hil.lock import PathBusy, lock_file_of, lock_path


def test_a_held_path_is_refused_naming_the_owner_then_free_after_release(tmp_path: Path) -> None:
    path = tmp_path / "servo_bus"
    first = lock_path(path)
    assert lock_file_of(path).read_text().strip() == str(os.getpid())
    with pytest.raises(PathBusy, match=rf"{path} is served by another aet-hil \(pid {os.getpid()}"):
        lock_path(path)
    first.release()
    assert not lock_file_of(path).exists()
    second = lock_path(path)
    assert second.took_over_pid is None and second.note() is None
    second.release()


def test_a_dead_runs_lock_file_is_taken_over_with_a_note(tmp_path: Path) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    path = tmp_path / "imu1"
    lock_file_of(path).write_text(f"{pid}\n")  # left behind by a killed aet-hil
    lock = lock_path(path)
    try:
        assert lock.took_over_pid == pid
        assert lock.note() == f"took over {path} from aet-hil pid {pid}, which is no longer running"
        assert lock_file_of(path).read_text().strip() == str(os.getpid())
    finally:
        lock.release()


def test_different_paths_in_one_directory_do_not_conflict(tmp_path: Path) -> None:
    a, b = lock_path(tmp_path / "servo_bus"), lock_path(tmp_path / "servo_bus2")
    a.release()
    b.release()
