"""One ``aet-hil`` per served path: a lock file beside each symlink (``{hil_dir}/.servo_bus.lock``).

The directory must be ours alone (:func:`~aet_rt.transport.paths.ensure_private_dir`), and the lock file is
opened without following a symlink: a planted ``.servo_bus.lock`` pointing elsewhere would otherwise have its
target truncated. The lock is an ``flock`` on that file, which also holds the owner's pid for the messages. The
kernel releases the lock when its process dies, however it dies, so a file left by a killed run is taken over
(said so), and a second run on the same paths refuses to start instead of silently taking the symlinks over.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from dataclasses import dataclass
from pathlib import Path

from aet_rt.transport.paths import ensure_private_dir, open_private_file


class PathBusy(ValueError):
    """Another running aet-hil serves this path."""


@dataclass
class PathLock:
    path: Path  # the served symlink
    lock_file: Path
    fd: int
    took_over_pid: int | None  # a dead run's pid found in the lock file

    def release(self) -> None:
        with contextlib.suppress(OSError):
            self.lock_file.unlink()  # while still locked: a newcomer either sees our lock or no file
        with contextlib.suppress(OSError):
            os.close(self.fd)

    def note(self) -> str | None:
        if self.took_over_pid is None:
            return None
        return f"took over {self.path} from aet-hil pid {self.took_over_pid}, which is no longer running"


def lock_file_of(path: Path) -> Path:
    return path.parent / f".{path.name}.lock"


def _pid_in(fd: int) -> int | None:
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 64).decode("ascii", "replace").strip()
    return int(text) if text.isdigit() else None


def lock_path(path: Path) -> PathLock:
    """Lock ``path`` for this process; :class:`PathBusy` naming the owner's pid if another aet-hil holds it."""
    lock_file = lock_file_of(path)
    ensure_private_dir(lock_file.parent)
    while True:
        fd = open_private_file(lock_file, os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = _pid_in(fd)
            os.close(fd)
            who = f"pid {owner}" if owner is not None else "another process"
            raise PathBusy(
                f"{path} is served by another aet-hil ({who}, lock {lock_file}): stop that one, or give this run "
                "its own paths and ports (a config that extends hil.yaml with its own devices: and hil.serve:)"
            ) from None
        if _same_file(fd, lock_file):
            break
        os.close(fd)  # the owner removed the file between our open and our lock: lock the new one
    previous = _pid_in(fd)
    os.ftruncate(fd, 0)
    os.lseek(fd, 0, os.SEEK_SET)
    os.write(fd, f"{os.getpid()}\n".encode())
    stale = previous if previous is not None and previous != os.getpid() else None
    return PathLock(path, lock_file, fd, stale)


def _same_file(fd: int, path: Path) -> bool:
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return False
    own = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)
