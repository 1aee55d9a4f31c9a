"""Private runtime directories and secret files, checked before use (never followed through a symlink).

A directory for a socket is ours alone: mode 0700 (no group or other bits), owned by our effective uid, a real
directory. A secret (a token) is a regular file owned by us (or root) with no group or other permission bits. Either
check refuses with an :class:`AccessError` naming the path and the reason, like ssh does for its keys.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path

from aet_rt.access.errors import AccessError

MAX_SECRET_BYTES = 4096
MIN_TOKEN_BYTES = 16


def runtime_dir(app: str) -> Path:
    """``$XDG_RUNTIME_DIR/<app>`` (per-user, cleared at logout), else ``<tmp>/<app>-<uid>`` (checked as private)."""
    base = os.environ.get("XDG_RUNTIME_DIR")
    if base and os.path.isabs(base):
        return Path(base) / app
    return Path(tempfile.gettempdir()) / f"{app}-{os.geteuid()}"


def private_dir(path: Path) -> Path:
    """``path`` as a directory only we can enter: created 0700 if missing (its parent must exist), refused if it
    is a symlink, not a directory, owned by another uid or open to group or others."""
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise AccessError(f"{path}: cannot create the private directory: {exc.strerror or exc}") from None
    try:
        st = os.lstat(path)
    except OSError as exc:
        raise AccessError(f"{path}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(st.st_mode):
        raise AccessError(f"{path}: is a symlink; a private directory must be a real directory")
    if not stat.S_ISDIR(st.st_mode):
        raise AccessError(f"{path}: not a directory")
    if st.st_uid != os.geteuid():
        raise AccessError(f"{path}: owned by uid {st.st_uid}, not by us (uid {os.geteuid()}): refused")
    if st.st_mode & 0o077:
        raise AccessError(f"{path}: mode {stat.S_IMODE(st.st_mode):04o} lets group or others in "
                          f"(chmod 700 {path}, or remove it and let it be made again)")
    return path


def read_secret(path: Path, what: str = "token file") -> bytes:
    """The contents of a secret file, trailing whitespace removed; refused unless the file is regular, ours (or
    root's), readable by nobody else, not a symlink, and holds at least :data:`MIN_TOKEN_BYTES` bytes."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as exc:
        reason = "is a symlink" if exc.errno == errno.ELOOP else (exc.strerror or str(exc))  # O_NOFOLLOW
        raise AccessError(f"{what} {path}: {reason}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise AccessError(f"{what} {path}: not a regular file")
        if st.st_uid not in (os.geteuid(), 0):
            raise AccessError(f"{what} {path}: owned by uid {st.st_uid}, not by us or root: refused")
        if st.st_mode & 0o077:
            raise AccessError(f"{what} {path}: mode {stat.S_IMODE(st.st_mode):04o} is readable by group or others "
                              f"(chmod 600 {path})")
        data = os.read(fd, MAX_SECRET_BYTES + 1)
    finally:
        os.close(fd)
    secret = data.rstrip()
    if len(data) > MAX_SECRET_BYTES:
        raise AccessError(f"{what} {path}: longer than {MAX_SECRET_BYTES} bytes")
    if len(secret) < MIN_TOKEN_BYTES or b"\n" in secret:
        raise AccessError(f"{what} {path}: needs one line of at least {MIN_TOKEN_BYTES} bytes "
                          "(e.g. openssl rand -hex 32)")
    return secret
