"""A guarded JSON-line server: the transport and admission rules shared by the operator interface and
``aet-hil``'s control port. What the lines mean is the handler's business; who may send them, and how many and
how fast, is decided here (``docs/operator.md`` describes the wire protocol).

* **Who.** A Unix-socket client is admitted if the kernel's peer credentials name our uid or root. A TCP client
  must send ``{"auth": "<token>"}`` as its first line within ``auth_timeout_s`` (compared in constant time).
* **How many.** At most ``max_clients`` connections at a time, handshakes included; one more gets a refusal
  line and is closed.
* **How much, how fast.** A line is at most ``max_line_bytes`` (the handler's work per line is bounded by it);
  at most ``max_lines_per_s`` lines per connection are handled (a faster client waits, unread, in its own socket
  buffer); a connection with no command line for ``idle_timeout_s`` is closed.
* **Replies.** One reply is written at a time and must be taken by the client within ``reply_timeout_s`` before
  the next line is read; a client that does not read is dropped, counted and logged (what waits for it is one
  reply and the kernel's socket buffer).
* **Bad lines.** A line the handler finds invalid gets its error reply, then the connection is closed: traffic of
  another protocol (an HTTP request, a shell script) never reaches a second line.
"""

from __future__ import annotations

import asyncio
import collections
import dataclasses
import hmac
import json
import os
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Protocol

from aet_rt.runtime.clock import Clock
from aet_rt.transport import LinkClosed
from aet_rt.transport.net import TcpLink, TcpListener
from aet_rt.transport.unix import PeerCredentials, UnixLink, UnixListener

AUTH_LINE_MAX = 8192  # a handshake line is a token, not a command: parsed only when this short
LINGER_S = 2.0  # after the last reply, how long the client's further bytes are read and discarded


@dataclass(frozen=True, slots=True)
class LineLimits:
    max_clients: int = 4
    idle_timeout_s: float = 60.0
    max_line_bytes: int = 16384
    max_lines_per_s: float = 50.0
    reply_timeout_s: float = 5.0
    auth_timeout_s: float = 5.0


class Answer(NamedTuple):
    reply: bytes  # one JSON line, newline included
    valid: bool  # False: the line was not a valid command; the connection is closed after the reply


Handler = Callable[[bytes], Awaitable[Answer]]
CredentialsOf = Callable[[UnixLink], PeerCredentials | None]


@dataclass(slots=True)
class LineCounters:
    accepted: int = 0
    lines: int = 0
    refused_full: int = 0
    refused_peer: int = 0
    refused_auth: int = 0
    closed_bad_line: int = 0
    closed_too_long: int = 0
    closed_idle: int = 0
    dropped_not_reading: int = 0
    rate_waits: int = 0
    handler_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


class _Listener(Protocol):
    async def open(self) -> None: ...
    async def close(self) -> None: ...


class _Closing(Exception):
    """End this connection: ``reply`` (if any) is written first; ``counter`` names what is counted."""

    def __init__(self, why: str, counter: str | None, reply: bytes | None = None) -> None:
        super().__init__(why)
        self.counter, self.reply = counter, reply


def error_line(reason: str) -> bytes:
    return (json.dumps({"ok": False, "error": reason}, separators=(",", ":")) + "\n").encode()


def link_credentials(link: UnixLink) -> PeerCredentials | None:
    return link.credentials


class LineServer:
    """Serves ``handler`` on a Unix socket and/or a TCP port under :class:`LineLimits` (see the module docstring)."""

    def __init__(self, name: str, handler: Handler, limits: LineLimits, clock: Clock, say: Callable[[str], None],
                 *, credentials: CredentialsOf = link_credentials) -> None:
        self.name, self.handler, self.limits, self.clock, self.say = name, handler, limits, clock, say
        self.credentials = credentials
        self.allowed_uids = frozenset({os.geteuid(), 0})
        self.counters = LineCounters()
        self.unix: UnixListener | None = None
        self.tcp: TcpListener | None = None
        self._token: bytes | None = None
        self._sessions: set[asyncio.Task[None]] = set()
        self._acceptors: list[asyncio.Task[None]] = []

    def listen_unix(self, path: Path) -> None:
        self.unix = UnixListener(path)

    def listen_tcp(self, host: str, port: int, token: bytes) -> None:
        self.tcp, self._token = TcpListener(host, port, half_close=True), token

    @property
    def connected(self) -> int:
        return len(self._sessions)

    def endpoints(self) -> list[str]:
        out = [f"unix={self.unix.path}"] if self.unix is not None else []
        if self.tcp is not None:
            host, port = self.tcp.address
            out.append(f"tcp={host}:{port}")
        return out

    async def open(self) -> LineServer:
        opened: list[_Listener] = []
        try:
            for listener in (self.unix, self.tcp):
                if listener is not None:
                    await listener.open()
                    opened.append(listener)
        except BaseException:
            for each in opened:
                await each.close()
            raise
        if self.unix is not None:
            self._acceptors.append(asyncio.create_task(self._accept(self.unix, False), name=f"{self.name}-unix"))
        if self.tcp is not None:
            self._acceptors.append(asyncio.create_task(self._accept(self.tcp, True), name=f"{self.name}-tcp"))
        return self

    async def close(self) -> None:
        tasks = [*self._acceptors, *self._sessions]
        for task in tasks:
            task.cancel()
        try:
            await asyncio.gather(*tasks, return_exceptions=True)
        finally:  # even when this close is itself cancelled (a daemon stopping its side tasks): the socket goes
            self._acceptors.clear()
            for listener in (self.unix, self.tcp):
                if listener is not None:
                    listener.abort()
        for listener in (self.unix, self.tcp):
            if listener is not None:
                await listener.close()

    @property
    def is_open(self) -> bool:
        return bool(self._acceptors)

    async def serve(self) -> None:
        """Serve until cancelled (opened first unless :meth:`open` was called), then close."""
        if not self.is_open:
            await self.open()
        try:
            await asyncio.Event().wait()
        finally:
            await self.close()

    async def _accept(self, listener: UnixListener | TcpListener, token: bool) -> None:
        while True:
            link: UnixLink | TcpLink = await listener.accept()
            task = asyncio.create_task(self._session(link, token), name=f"{self.name}-session")
            self._sessions.add(task)
            task.add_done_callback(self._sessions.discard)

    # --- one connection ---------------------------------------------------------------------------------------

    async def _session(self, link: UnixLink | TcpLink, token: bool) -> None:
        who = _describe(link)
        try:
            self._admit(link)
            reader = _LineReader(link, self.limits.max_line_bytes)
            if token:
                await self._handshake(reader)
            await self._serve_lines(link, reader)
        except _Closing as end:
            if end.counter is not None:
                setattr(self.counters, end.counter, getattr(self.counters, end.counter) + 1)
            self.say(f"{self.name}: {who}: {end}")
            await self._finish(link, end.reply)
        except LinkClosed:
            await self._finish(link, None)
        except BaseException:
            link.abort()
            raise

    def _admit(self, link: UnixLink | TcpLink) -> None:
        if self.connected > self.limits.max_clients:  # this session is one of them
            raise _Closing(f"refused: {self.limits.max_clients} clients already connected", "refused_full",
                           error_line(f"too many clients ({self.limits.max_clients} connected); try later"))
        if isinstance(link, UnixLink):
            cred = self.credentials(link)
            if cred is None or cred.uid not in self.allowed_uids:
                uid = "unknown" if cred is None else cred.uid
                raise _Closing(f"refused: peer uid {uid} is not the daemon's user or root", "refused_peer",
                               error_line("not allowed: this socket serves only its owner's user"))
        self.counters.accepted += 1

    async def _handshake(self, reader: _LineReader) -> None:
        assert self._token is not None
        line = await reader.next_line(self.clock, self.limits.auth_timeout_s, "no authentication line")
        if not hmac.compare_digest(_auth_token(line), self._token):
            raise _Closing("refused: authentication failed", "refused_auth", error_line("authentication failed"))
        await self._reply(reader.link, b'{"ok":true,"auth":"accepted"}\n')

    async def _serve_lines(self, link: UnixLink | TcpLink, reader: _LineReader) -> None:
        bucket = _Bucket(self.limits.max_lines_per_s, self.clock.now())
        while True:
            line = await reader.next_line(self.clock, self.limits.idle_timeout_s, "idle")
            wait = bucket.take(self.clock.now())
            if wait > 0.0:
                self.counters.rate_waits += 1
                await self.clock.sleep(wait)
            self.counters.lines += 1
            try:
                answer = await self.handler(line)
            except Exception as exc:  # a handler bug: this connection ends, the server and the vehicle go on
                self.counters.handler_errors += 1
                raise _Closing(f"closed: the handler failed on a line ({type(exc).__name__}: {exc})", None,
                               error_line(f"internal error ({type(exc).__name__}); connection closed")) from None
            if not answer.valid:
                raise _Closing("closed after a line that is not a valid command", "closed_bad_line", answer.reply)
            await self._reply(link, answer.reply)

    async def _reply(self, link: UnixLink | TcpLink, reply: bytes) -> None:
        link.write(reply)
        try:
            await self.clock.wait_for(link.drain(), self.limits.reply_timeout_s)
        except TimeoutError:
            link.abort()  # what waits for it is dropped with it
            raise _Closing(f"dropped: did not read its replies for {self.limits.reply_timeout_s:g} s",
                           "dropped_not_reading") from None

    async def _finish(self, link: UnixLink | TcpLink, reply: bytes | None) -> None:
        """Write the last reply if the client takes it in time, send EOF, and discard what it still sends for a
        moment before closing: a socket closed with unread bytes resets, and the reset can overtake the reply."""
        try:
            if reply is not None and link.is_open:
                link.write(reply)
            await self.clock.wait_for(link.drain(), self.limits.reply_timeout_s)
            link.write_eof()
            await self.clock.wait_for(_discard(link), LINGER_S)
        except (LinkClosed, TimeoutError):
            pass
        finally:
            link.abort()


async def _discard(link: UnixLink | TcpLink) -> None:
    while True:
        await link.read(65536)  # until the client's EOF: LinkClosed


def _describe(link: UnixLink | TcpLink) -> str:
    if isinstance(link, UnixLink):
        cred = link.credentials
        return "unix client" + ("" if cred is None else f" (pid {cred.pid}, uid {cred.uid})")
    return link.name


def _auth_token(line: bytes) -> bytes:
    """The token of a ``{"auth": "<token>"}`` line, or b"" (never equal to a token) for anything else."""
    if len(line) > AUTH_LINE_MAX:
        return b""
    try:
        data = json.loads(line)
    except (ValueError, RecursionError):
        return b""
    token = data.get("auth") if isinstance(data, dict) and len(data) == 1 else None
    return token.encode("utf-8", "surrogatepass") if isinstance(token, str) else b""


class _Bucket:
    """Token bucket of lines: ``rate`` per second, a burst of one second's worth."""

    def __init__(self, rate: float, now: float) -> None:
        self.rate, self.capacity = rate, max(1.0, rate)
        self.tokens, self.at = self.capacity, now

    def take(self, now: float) -> float:
        """Take one line; return how long to wait before handling it (0: now)."""
        self.tokens = min(self.capacity, self.tokens + (now - self.at) * self.rate)
        self.at = now
        self.tokens -= 1.0
        return 0.0 if self.tokens >= 0.0 else -self.tokens / self.rate


class _LineReader:
    """Complete lines from a link, each within a deadline, none longer than ``limit`` bytes."""

    def __init__(self, link: UnixLink | TcpLink, limit: int) -> None:
        self.link, self.limit = link, limit
        self._buffer = bytearray()
        self._lines: collections.deque[bytes] = collections.deque()

    async def next_line(self, clock: Clock, within_s: float, what: str) -> bytes:
        """The next non-blank line; :class:`_Closing` if none comes within ``within_s`` or one is too long."""
        deadline = clock.now() + within_s
        while True:
            while self._lines:
                line = self._lines.popleft()
                if len(line) > self.limit:
                    raise self._too_long()
                if line.strip():
                    return line
            if len(self._buffer) > self.limit:
                raise self._too_long()
            try:
                async with clock.timeout(max(deadline - clock.now(), 0.0)):
                    chunk = await self.link.read(self.limit + 1)
            except TimeoutError:
                raise _Closing(f"closed: {what} for {within_s:g} s", "closed_idle",
                               error_line(f"{what} for {within_s:g} s; connection closed")) from None
            self._take(chunk)

    def _too_long(self) -> _Closing:
        return _Closing(f"closed: a line longer than {self.limit} bytes", "closed_too_long",
                        error_line(f"line too long ({self.limit} bytes max); connection closed"))

    def _take(self, chunk: bytes) -> None:
        self._buffer += chunk
        if b"\n" in chunk:
            *lines, rest = bytes(self._buffer).split(b"\n")
            self._lines.extend(lines)
            self._buffer = bytearray(rest)
