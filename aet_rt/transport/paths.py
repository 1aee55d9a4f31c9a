"""Filesystem paths a link depends on: the private directory of served ptys, and device paths checked before use.

A served pty's path is a symlink in a directory (``configs/hil.yaml``: ``{hil_dir}``, see
:func:`aet_rt.config.links.default_hil_dir`). Whoever can write in that directory can point the runtime at their
own pty and play its servos or IMUs; so the directory must be ours alone (a real directory, owned by us, no group
or other access), and so must each directory above it unless it is sticky (``/tmp``: others cannot rename what is
ours in it). A device path is opened only if it ends at a character device (a pty for a ``pty:`` link) reached
through symlinks that we or root made.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import sys
from pathlib import Path

from aet_rt.transport.errors import OpenFailed, TransportError

PRIVATE_DIR_MODE = 0o700
_LINUX = sys.platform.startswith("linux")
_PTY_SLAVE_MAJORS = range(136, 144)  # Linux: UNIX98_PTY_SLAVE_MAJOR and the 7 majors after it


class UnsafePath(TransportError, PermissionError):
    """A directory or file that is not ours alone, or not what it should be: ``path`` names it, ``reason`` why."""

    def __init__(self, path: Path, reason: str) -> None:
        self.path, self.reason = path, reason
        super().__init__(f"{path}: refused: {reason}")


class UnsafeDevicePath(OpenFailed):
    """A link path that does not lead to the device it should: ``target`` is what it points to."""

    def __init__(self, port: str, target: str, reason: str) -> None:
        self.target = target
        super().__init__(port, f"{reason} (it points to {target})", errno.EPERM)


def _trusted(uid: int) -> bool:
    return uid in (0, os.getuid())


def _check_ancestors(path: Path) -> None:
    """Every directory above ``path`` is ours or root's, and writable by others only if sticky."""
    for parent in path.parents:
        st = os.stat(parent)
        if not _trusted(st.st_uid):
            raise UnsafePath(path, f"{parent} above it is owned by uid {st.st_uid}")
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not st.st_mode & stat.S_ISVTX:
            raise UnsafePath(path, f"{parent} above it is writable by others and not sticky")


def ensure_private_dir(path: Path) -> Path:
    """Create ``path`` (and missing directories above it) with mode 0700; refuse it (:class:`UnsafePath`) unless
    it is a real directory owned by us with no group or other access. Returns ``path``."""
    missing = [p for p in (path, *path.parents) if not os.path.lexists(p)]
    for directory in reversed(missing):  # the ones we make above it are private too
        with contextlib.suppress(FileExistsError):  # made meanwhile, by us or not: judged below as any other
            os.mkdir(directory, PRIVATE_DIR_MODE)
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise UnsafePath(path, f"it is a symlink (to {os.readlink(path)}); give the real directory")
    if not stat.S_ISDIR(st.st_mode):
        raise UnsafePath(path, "it is not a directory")
    if st.st_uid != os.getuid():
        raise UnsafePath(path, f"it is owned by uid {st.st_uid}, not by us (uid {os.getuid()}); remove it "
                                    "or choose another directory")
    if st.st_mode & 0o077:
        raise UnsafePath(path, f"its mode is {stat.S_IMODE(st.st_mode):04o}, not 0700 (chmod 700 {path})")
    _check_ancestors(path)
    return path


def open_private_file(path: Path, flags: int, mode: int = 0o600) -> int:
    """``os.open`` without following a symlink at ``path`` (close-on-exec); :class:`UnsafePath` if ``path`` is a
    symlink (naming where it points) or not a regular file."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, mode)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise UnsafePath(path, f"a symlink (to {os.readlink(path)}), not a file of ours") from None
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise UnsafePath(path, "not a regular file")
    return fd


def _describe(st: os.stat_result) -> str:
    mode = st.st_mode
    for test, what in ((stat.S_ISREG, "a regular file"), (stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISBLK, "a block device")):
        if test(mode):
            return what
    return "a character device"


def is_pty_device(st: os.stat_result, real: str) -> bool:
    if not stat.S_ISCHR(st.st_mode):
        return False
    if _LINUX:
        return os.major(st.st_rdev) in _PTY_SLAVE_MAJORS
    return real.startswith(("/dev/pts/", "/dev/ttys"))  # BSD and macOS: by name


def check_device_path(port: str, *, pty: bool) -> os.stat_result | None:
    """The device ``port`` leads to, if it may be opened as a link: each symlink on the way made by us or root,
    ending at a character device (a pty slave when ``pty``, owned by us or root: another user's pty would be
    their emulator). Raises :class:`UnsafeDevicePath` naming the path and what it points to."""
    real = os.path.realpath(port)
    _check_symlink_owners(port, real)
    try:
        st = os.stat(port)
    except FileNotFoundError:
        return None  # absent: pyserial's open says so, with its own errno
    if not stat.S_ISCHR(st.st_mode):
        raise UnsafeDevicePath(port, real, f"not a {'pty' if pty else 'serial device'}: {_describe(st)}")
    if pty and not is_pty_device(st, real):
        raise UnsafeDevicePath(port, real, "not a pty: a character device of another kind")
    if pty and not _trusted(st.st_uid):
        raise UnsafeDevicePath(port, real, f"a pty of another user (uid {st.st_uid})")
    return st


def _check_symlink_owners(port: str, real: str) -> None:
    path, seen = port, 0
    while os.path.islink(path) and seen < 40:
        owner = os.lstat(path).st_uid
        if not _trusted(owner):
            raise UnsafeDevicePath(port, real, f"{path} is a symlink made by uid {owner}")
        path = os.path.join(os.path.dirname(path), os.readlink(path))
        seen += 1


def check_opened_device(port: str, fd: int, expected: os.stat_result | None) -> None:
    """The descriptor opened for ``port`` is the device :func:`check_device_path` saw (not swapped meanwhile)."""
    st = os.fstat(fd)
    if expected is not None and (st.st_rdev, st.st_mode) != (expected.st_rdev, expected.st_mode):
        raise UnsafeDevicePath(port, os.path.realpath(port), "the device changed between the check and the open")
    if not stat.S_ISCHR(st.st_mode):
        raise UnsafeDevicePath(port, os.path.realpath(port), f"opened {_describe(st)}, not a device")
