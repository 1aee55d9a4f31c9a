"""Unix stream sockets: a listener whose accepted connections carry the peer's credentials (SO_PEERCRED).

The socket file is made mode 0600 inside a directory the caller has checked (``aet_rt.access.private_dir``); a
stale socket left by a process that died is replaced, one another process still serves is refused.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import stat
import struct
from dataclasses import dataclass
from pathlib import Path

from aet_rt.transport import registry
from aet_rt.transport.base import LinkInfo, LinkKind
from aet_rt.transport.errors import LinkClosed, OpenFailed
from aet_rt.transport.link import StreamProtocol, describe_os_error
from aet_rt.transport.net import TcpLink

MAX_PATH_BYTES = 107  # sun_path is 108 bytes with the terminating NUL
_UCRED = struct.Struct("3i")  # struct ucred: pid, uid, gid


@dataclass(frozen=True, slots=True)
class PeerCredentials:
    pid: int
    uid: int
    gid: int


def socket_credentials(sock: socket.socket) -> PeerCredentials:
    """The credentials the kernel recorded for the far end of a connected Unix socket (Linux SO_PEERCRED)."""
    pid, uid, gid = _UCRED.unpack(sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, _UCRED.size))
    return PeerCredentials(pid, uid, gid)


class UnixLink(TcpLink):
    """An accepted Unix-socket connection: a stream link like :class:`TcpLink`, plus :attr:`credentials`."""

    def __init__(self, name: str) -> None:
        super().__init__("", 0, name=name)
        self._info = LinkInfo(name, LinkKind.UNIX)
        self.credentials: PeerCredentials | None = None

    @property
    def peer_address(self) -> None:
        return None


class UnixListener:
    """Listens on a socket file (mode 0600); ``await accept()`` yields each connection as an open :class:`UnixLink`."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.name = f"unix-listen:{path}"
        self._server: asyncio.Server | None = None
        self._pending: asyncio.Queue[UnixLink] | None = None

    async def open(self) -> None:
        if len(os.fsencode(self.path)) > MAX_PATH_BYTES:
            raise OpenFailed(self.name, f"socket path longer than {MAX_PATH_BYTES} bytes", None)
        await self._clear_stale()
        loop = asyncio.get_running_loop()
        self._pending = asyncio.Queue()
        old = os.umask(0o177)  # the file is 0600 from the start, not only after the chmod below
        try:
            self._server = await loop.create_unix_server(self._make_protocol, path=os.fspath(self.path))
        except OSError as exc:
            raise OpenFailed(self.name, *describe_os_error(exc)) from exc
        finally:
            os.umask(old)
        os.chmod(self.path, 0o600)
        registry.register(self)

    async def accept(self) -> UnixLink:
        if self._pending is None or self._server is None:
            raise LinkClosed(self.name, "not listening")
        return await self._pending.get()

    async def close(self) -> None:
        server = self._server
        self.abort()
        if server is not None:
            await server.wait_closed()

    def abort(self) -> None:
        registry.unregister(self)
        if self._server is not None:
            self._server.close()
            self._server = None
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
        while self._pending is not None and not self._pending.empty():
            self._pending.get_nowait().abort()

    async def _clear_stale(self) -> None:
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            return
        if not stat.S_ISSOCK(st.st_mode):
            raise OpenFailed(self.name, "the path exists and is not a socket", None)
        try:
            _, writer = await asyncio.open_unix_connection(os.fspath(self.path))
        except (ConnectionRefusedError, FileNotFoundError):
            os.unlink(self.path)  # nobody listens: a socket left by a process that died
            return
        writer.close()
        with contextlib.suppress(OSError):
            await writer.wait_closed()
        raise OpenFailed(self.name, "another process is serving this socket", None)

    def _make_protocol(self) -> asyncio.Protocol:
        return _UnixAcceptProtocol(UnixLink(f"unix:{self.path}"), self)

    def _hand_over(self, link: UnixLink) -> None:
        assert self._pending is not None
        self._pending.put_nowait(link)


class _UnixAcceptProtocol(StreamProtocol):
    def __init__(self, link: UnixLink, listener: UnixListener) -> None:
        super().__init__(link, half_close=True)  # `echo CMD | socat - UNIX-CONNECT:…` still gets its reply
        self._unix = link
        self._listener = listener

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        link = self._unix
        link._bind(transport)
        sock = transport.get_extra_info("socket")
        if sock is not None:
            with contextlib.suppress(OSError):
                link.credentials = socket_credentials(sock)
        link._mark_open()
        self._listener._hand_over(link)
