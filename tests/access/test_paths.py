"""Private directories and token files: refused unless ours alone; and a real second uid refused by the socket."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import socket
import tempfile
from pathlib import Path

import pytest

from aet_rt.access import AccessError, private_dir, read_secret
from aet_rt.access.lines import LineLimits, LineServer
from aet_rt.runtime.clock import RealClock
from tests.access.test_lines import Stub
from tests.external import in_ci

TOKEN = "0123456789abcdef0123456789abcdef\n"


def test_a_private_dir_is_made_0700(tmp_path: Path) -> None:
    path = private_dir(tmp_path / "run")
    assert (path.stat().st_mode & 0o777) == 0o700
    assert private_dir(path) == path  # and accepted again as it is


@pytest.mark.parametrize("mode", [0o750, 0o705, 0o777, 0o1777])
def test_a_dir_open_to_others_is_refused(tmp_path: Path, mode: int) -> None:
    path = tmp_path / "run"
    path.mkdir()
    path.chmod(mode)
    with pytest.raises(AccessError, match="lets group or others in"):
        private_dir(path)


def test_a_symlinked_dir_is_refused(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir(mode=0o700)
    (tmp_path / "run").symlink_to(tmp_path / "real")
    with pytest.raises(AccessError, match="symlink"):
        private_dir(tmp_path / "run")


def test_a_dir_of_another_uid_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = private_dir(tmp_path / "run")
    monkeypatch.setattr(os, "geteuid", lambda: os.stat(path).st_uid + 1)  # as if another user had made it
    with pytest.raises(AccessError, match="not by us"):
        private_dir(path)


def _token(tmp_path: Path, mode: int, text: str = TOKEN) -> Path:
    path = tmp_path / "token"
    path.write_text(text)
    path.chmod(mode)
    return path


@pytest.mark.parametrize("mode", [0o600, 0o400])
def test_a_0600_token_is_read(tmp_path: Path, mode: int) -> None:
    assert read_secret(_token(tmp_path, mode)) == TOKEN.strip().encode()


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o660])
def test_a_token_readable_by_others_is_refused(tmp_path: Path, mode: int) -> None:
    with pytest.raises(AccessError, match="readable by group or others"):
        read_secret(_token(tmp_path, mode))


def test_a_symlinked_or_short_token_is_refused(tmp_path: Path) -> None:
    (tmp_path / "link").symlink_to(_token(tmp_path, 0o600))
    with pytest.raises(AccessError, match="symlink"):
        read_secret(tmp_path / "link")
    with pytest.raises(AccessError, match="at least 16 bytes"):
        read_secret(_token(tmp_path, 0o600, "short\n"))


def _client_as(uid: int, path: Path, out: int) -> None:
    """In a forked child: drop to ``uid``, send a command, write what comes back to ``out``, exit."""
    code = 1
    try:
        os.setgroups([])
        os.setgid(uid)
        os.setuid(uid)
        with socket.socket(socket.AF_UNIX) as s:
            s.settimeout(30)
            s.connect(os.fspath(path))
            s.sendall(b'{"cmd": "status"}\n')
            while chunk := s.recv(4096):
                os.write(out, chunk)
        code = 0
    finally:
        os._exit(code)


def test_a_real_second_uid_is_refused_by_the_peer_check() -> None:
    """As root: a forked child that setuid()s to 65534 reaches the socket (made reachable on purpose) and is
    refused by the credentials the kernel reports."""
    if os.geteuid() != 0:
        if in_ci():
            pytest.fail("CI=true: this test needs root (it runs a client under a second uid)", pytrace=False)
        pytest.skip("needs root to run a client under a second uid (the injected-credentials test covers the rule)")
    where = Path(tempfile.mkdtemp(prefix="aet-uid-"))
    read_end, write_end = os.pipe()
    try:
        where.chmod(0o755)  # not private: only so that the second uid can reach the socket and meet the check
        said: list[str] = []

        async def main() -> int:
            clock = RealClock()
            server = LineServer("test", Stub(clock), LineLimits(), clock, said.append)  # type: ignore[arg-type]
            server.listen_unix(where / "s.sock")
            await server.open()
            try:
                (where / "s.sock").chmod(0o666)
                pid = os.fork()
                if pid == 0:
                    _client_as(65534, where / "s.sock", write_end)
                for _ in range(600):  # a hang guard, not a timing check
                    done, status = os.waitpid(pid, os.WNOHANG)
                    if done:
                        break
                    await asyncio.sleep(0.05)
                else:
                    os.kill(pid, 9)
                    os.waitpid(pid, 0)
                    pytest.fail("the client under uid 65534 did not finish")
                assert server.counters.refused_peer == 1 and server.counters.accepted == 0
                return os.waitstatus_to_exitcode(status)
            finally:
                await server.close()

        assert asyncio.run(main()) == 0
        os.close(write_end)
        write_end = -1
        out = b""
        while chunk := os.read(read_end, 4096):
            out += chunk
        assert json.loads(out) == {"ok": False, "error": "not allowed: this socket serves only its owner's user"}
        assert any("peer uid 65534" in s for s in said)
    finally:
        os.close(read_end)
        if write_end >= 0:
            os.close(write_end)
        shutil.rmtree(where, ignore_errors=True)
