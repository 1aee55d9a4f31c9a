"""The guarded line server on the virtual clock, with a stub handler: who is admitted, how many, how much, how
fast, and what ends a connection. The clients are real Unix and TCP sockets in this process."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import socket
import tempfile
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path

import pytest

from aet_rt.access.lines import Answer, LineLimits, LineServer
from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.transport import PeerCredentials, UnixLink

TOKEN = b"0123456789abcdef0123456789abcdef"
DEFAULT = LineLimits()


@pytest.fixture
def sock_dir() -> Iterator[Path]:
    path = Path(tempfile.mkdtemp(prefix="aet-lines-"))  # short: a socket path is < 108 bytes
    yield path
    shutil.rmtree(path, ignore_errors=True)


class Stub:
    """Answers ``{"cmd": ...}`` lines; anything else is not a command. Records each line with its virtual time."""

    def __init__(self, clock: VirtualClock, reply_bytes: int = 0) -> None:
        self.clock, self.reply_bytes = clock, reply_bytes
        self.lines: list[tuple[float, bytes]] = []

    async def __call__(self, line: bytes) -> Answer:
        self.lines.append((self.clock.now(), line))
        try:
            valid = isinstance(json.loads(line), dict)
        except ValueError:
            valid = False
        if not valid:
            return Answer(b'{"ok":false,"error":"not a command"}\n', False)
        return Answer(json.dumps({"ok": True, "pad": "x" * self.reply_bytes}).encode() + b"\n", True)


Scenario = Callable[[LineServer, Stub, VirtualClock], Awaitable[None]]


def serve(sock_dir: Path, scenario: Scenario, limits: LineLimits = DEFAULT, *, tcp: bool = False,
          reply_bytes: int = 0, credentials: Callable[[UnixLink], PeerCredentials | None] | None = None,
          ) -> list[str]:
    """Run ``scenario`` against an open server on the virtual clock; the server's log lines."""
    said: list[str] = []

    async def main() -> None:
        clock = VirtualClock.current()
        stub = Stub(clock, reply_bytes)
        kwargs = {} if credentials is None else {"credentials": credentials}
        server = LineServer("test", stub, limits, clock, said.append, **kwargs)
        server.listen_unix(sock_dir / "s.sock")
        if tcp:
            server.listen_tcp("127.0.0.1", 0, TOKEN)
        await server.open()
        try:
            await scenario(server, stub, clock)
        finally:
            await server.close()

    run_virtual(main())
    return said


async def connect(server: LineServer) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    assert server.unix is not None
    return await asyncio.open_unix_connection(os.fspath(server.unix.path))


async def connect_tcp(server: LineServer) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    assert server.tcp is not None
    return await asyncio.open_connection(*server.tcp.address)


async def until_closed(reader: asyncio.StreamReader) -> list[dict[str, object]]:
    data = b""
    while chunk := await reader.read(65536):
        data += chunk
    return [json.loads(line) for line in data.splitlines()]


def close(writer: asyncio.StreamWriter) -> None:
    writer.close()


def test_the_socket_file_is_0600_and_goes_at_close(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        assert server.unix is not None
        assert (server.unix.path.stat().st_mode & 0o777) == 0o600

    serve(sock_dir, scenario)
    assert not (sock_dir / "s.sock").exists()


def test_a_peer_of_another_uid_is_refused_and_logged(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect(server)
        writer.write(b'{"cmd": "status"}\n')
        replies = await until_closed(reader)
        close(writer)
        assert replies == [{"ok": False, "error": "not allowed: this socket serves only its owner's user"}]
        assert stub.lines == [] and server.counters.refused_peer == 1 and server.counters.accepted == 0

    said = serve(sock_dir, scenario, credentials=lambda link: PeerCredentials(pid=4242, uid=54321, gid=54321))
    assert any("peer uid 54321" in s for s in said)


def test_our_own_uid_is_admitted(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect(server)
        writer.write(b'{"cmd": "status"}\n')
        assert json.loads(await reader.readline())["ok"] is True
        close(writer)
        assert server.counters.accepted == 1

    serve(sock_dir, scenario)


def test_a_client_past_the_limit_is_refused_with_a_reply(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        first = [await connect(server) for _ in range(2)]
        await clock.sleep(0.01)
        reader, writer = await connect(server)
        assert "too many clients" in str((await until_closed(reader))[0]["error"])
        close(writer)
        for r, w in first:  # those admitted are still served
            w.write(b'{"cmd": "status"}\n')
            assert json.loads(await r.readline())["ok"] is True
            close(w)
        assert server.counters.refused_full == 1

    serve(sock_dir, scenario, LineLimits(max_clients=2))


def test_an_idle_client_is_closed_after_the_idle_timeout(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect(server)
        start = clock.now()
        await clock.sleep(50.0)
        writer.write(b'{"cmd": "status"}\n')  # a command at 50 s: the next 60 s start from here
        assert json.loads(await reader.readline())["ok"] is True
        replies = await until_closed(reader)
        close(writer)
        assert clock.now() - start == pytest.approx(110.0, abs=0.01)
        assert replies == [{"ok": False, "error": "idle for 60 s; connection closed"}]
        assert server.counters.closed_idle == 1

    serve(sock_dir, scenario, LineLimits(idle_timeout_s=60.0))


def test_a_line_longer_than_the_cap_closes_the_connection(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect(server)
        writer.write(b"x" * 5000)  # no newline
        replies = await until_closed(reader)
        close(writer)
        assert "line too long (1024 bytes max)" in str(replies[0]["error"])
        assert stub.lines == [] and server.counters.closed_too_long == 1

    serve(sock_dir, scenario, LineLimits(max_line_bytes=1024))


def test_http_request_text_closes_the_connection_before_its_body(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect(server)
        body = b'{"cmd": "mode", "mode": "arm"}\n'
        writer.write(b"POST /api HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
                     b"Content-Length: %d\r\n\r\n%s" % (len(body), body))
        replies = await until_closed(reader)
        close(writer)
        assert replies == [{"ok": False, "error": "not a command"}]
        assert [line for _, line in stub.lines] == [b"POST /api HTTP/1.1\r"]  # the body never reached the handler
        assert server.counters.closed_bad_line == 1

    serve(sock_dir, scenario)


def test_a_flood_is_handled_at_the_rate_limit(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect(server)
        start = clock.now()
        writer.write(b'{"cmd": "status"}\n' * 500)
        for _ in range(500):
            assert json.loads(await reader.readline())["ok"] is True
        close(writer)
        times = [t - start for t, _ in stub.lines]
        assert len(times) == 500
        for second in range(1, 9):  # a burst of one second's worth, then the rate
            assert sum(t < second for t in times) <= 50 + 50 * second
        assert times[-1] == pytest.approx((500 - 50) / 50, abs=0.05)

    serve(sock_dir, scenario, LineLimits(max_lines_per_s=50.0))


def test_a_client_that_never_reads_is_dropped_counted_and_logged(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        _, writer = await connect(server)
        sock = writer.get_extra_info("socket")
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        writer.write(b'{"cmd": "status"}\n' * 20000)  # and never read a reply
        while server.counters.dropped_not_reading == 0 and clock.now() < 600.0:
            await clock.sleep(1.0)
        assert server.counters.dropped_not_reading == 1
        handled = len(stub.lines)
        await clock.sleep(10.0)
        assert len(stub.lines) == handled < 20000  # nothing more is handled for it
        assert server.connected == 0
        writer.transport.abort()
        other_reader, other = await connect(server)  # and the server goes on
        other.write(b'{"cmd": "status"}\n')
        assert json.loads(await other_reader.readline())["ok"] is True
        close(other)

    said = serve(sock_dir, scenario, LineLimits(max_lines_per_s=1000.0, reply_timeout_s=5.0), reply_bytes=4000)
    assert any("dropped: did not read its replies for 5 s" in s for s in said)


def test_a_handler_that_raises_ends_only_that_connection(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        async def broken(line: bytes) -> Answer:
            if line.startswith(b"boom"):
                raise RecursionError("maximum recursion depth exceeded")
            return await stub(line)

        server.handler = broken
        reader, writer = await connect(server)
        writer.write(b"boom\n")
        replies = await until_closed(reader)
        close(writer)
        assert "internal error (RecursionError)" in str(replies[0]["error"])
        reader, writer = await connect(server)
        writer.write(b'{"cmd": "status"}\n')
        assert json.loads(await reader.readline())["ok"] is True
        close(writer)
        assert server.counters.handler_errors == 1

    serve(sock_dir, scenario)


# -- TCP: the token comes first ---------------------------------------------------------------------------------


def test_tcp_without_the_token_is_refused(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect_tcp(server)
        writer.write(b'{"cmd": "status"}\n{"cmd": "status"}\n')
        replies = await until_closed(reader)
        close(writer)
        assert replies == [{"ok": False, "error": "authentication failed"}]
        assert stub.lines == [] and server.counters.refused_auth == 1

    serve(sock_dir, scenario, tcp=True)


@pytest.mark.parametrize("line", [
    b'{"auth": "0123456789abcdef0123456789abcdeF"}',  # one character off
    b'{"auth": "0123456789abcdef"}',  # a prefix
    b'{"auth": "0123456789abcdef0123456789abcdef", "cmd": "status"}',  # the token with something else
    b'{"auth": 1}',
    b"0123456789abcdef0123456789abcdef",  # bare
    b"[" * 5000,
])
def test_tcp_with_a_wrong_token_is_refused(sock_dir: Path, line: bytes) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect_tcp(server)
        writer.write(line + b'\n{"cmd": "status"}\n')
        replies = await until_closed(reader)
        close(writer)
        assert replies == [{"ok": False, "error": "authentication failed"}]
        assert stub.lines == []

    serve(sock_dir, scenario, tcp=True)


def test_tcp_with_the_token_is_served(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect_tcp(server)
        writer.write(b'{"auth": "%s"}\n{"cmd": "status"}\n' % TOKEN)
        writer.write_eof()  # a half-close (socat, nc -N): the replies still come
        replies = await until_closed(reader)
        close(writer)
        assert [r["ok"] for r in replies] == [True, True] and replies[0]["auth"] == "accepted"
        assert len(stub.lines) == 1

    serve(sock_dir, scenario, tcp=True)


def test_tcp_silent_before_the_token_is_closed_after_the_auth_timeout(sock_dir: Path) -> None:
    async def scenario(server: LineServer, stub: Stub, clock: VirtualClock) -> None:
        reader, writer = await connect_tcp(server)
        start = clock.now()
        replies = await until_closed(reader)
        close(writer)
        assert clock.now() - start == pytest.approx(5.0, abs=0.01)
        assert replies == [{"ok": False, "error": "no authentication line for 5 s; connection closed"}]

    serve(sock_dir, scenario, LineLimits(auth_timeout_s=5.0), tcp=True)
