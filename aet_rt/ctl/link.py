"""One connection to the operator interface: JSON lines over the private Unix socket, or over TCP after the token.

Synchronous on purpose: the client sends one command and waits for its one reply; nothing here needs an event loop.
Every way the connection can fail (no socket, a refused directory, the daemon gone mid-reply, a refused token) is a
:class:`CtlConnectionError` whose message names where we tried to connect, so the caller maps it to exit 2.
"""

from __future__ import annotations

import json
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aet_rt.access import AccessError, read_secret, runtime_dir

APP, NAME = "aet-rt", "operator"  # the daemon's names for its socket (aet_rt/app/operator.py)
TIMEOUT_S = 10.0  # the daemon answers within a tick or two; a waypoints line that long means it is wedged
MAX_REPLY_BYTES = 1 << 20
# Refusals the line server (aet_rt/access/lines.py) sends instead of a reply: who may connect, not what a command
# may do, so they are connection errors (exit 2), not refused commands (exit 1).
ACCESS_REFUSALS = ("not allowed:", "too many clients", "authentication failed")


class CtlConnectionError(Exception):
    """The daemon could not be reached or dropped us; the message names the socket or the address."""


def default_socket() -> Path:
    """Where ``aet-run --operator`` serves by default: the same rule as the daemon (aet_rt.access.runtime_dir)."""
    return runtime_dir(APP) / f"{NAME}.sock"


@dataclass(frozen=True, slots=True)
class CtlEndpoint:
    """Where to connect: a Unix socket path, or a TCP ``host:port`` with a token file."""

    socket_path: Path | None = None
    tcp: tuple[str, int] | None = None
    token_file: Path | None = None

    def describe(self) -> str:
        if self.tcp is not None:
            return f"tcp {self.tcp[0]}:{self.tcp[1]}"
        return f"socket {self.socket_path}"


def parse_hostport(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:5760`` for IPv6) → (host, port); ValueError with the reason."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--tcp wants HOST:PORT, not {text!r}")
    return host.strip("[]"), int(port)


class OperatorLink:
    """A connected client: :meth:`request` sends one command object and returns its reply object."""

    def __init__(self, endpoint: CtlEndpoint, timeout_s: float = TIMEOUT_S) -> None:
        self.endpoint = endpoint
        token = _token(endpoint) if endpoint.tcp is not None else None  # a bad token file needs no connection
        self._sock = _connect(endpoint, timeout_s)
        self._buffer = b""
        if token is not None:
            self.request({"auth": token})

    def __enter__(self) -> OperatorLink:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def close(self) -> None:
        self._sock.close()

    def request(self, command: dict[str, Any]) -> dict[str, Any]:
        self._send(command)
        reply = self._receive()
        error = str(reply.get("error", ""))
        if reply.get("ok") is False and error.startswith(ACCESS_REFUSALS):
            raise CtlConnectionError(f"{self.endpoint.describe()}: the daemon refused the connection: {error}")
        return reply

    def _send(self, obj: dict[str, Any]) -> None:
        line = json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n"
        try:
            self._sock.sendall(line.encode())
        except OSError as exc:
            raise CtlConnectionError(f"{self.endpoint.describe()}: sending failed: {exc.strerror or exc}") from None

    def _receive(self) -> dict[str, Any]:
        while b"\n" not in self._buffer:
            chunk = self._read()
            if not chunk:
                raise CtlConnectionError(f"{self.endpoint.describe()}: the daemon closed the connection "
                                         "without a reply (stopped?)")
            self._buffer += chunk
            if len(self._buffer) > MAX_REPLY_BYTES:
                raise CtlConnectionError(f"{self.endpoint.describe()}: reply longer than {MAX_REPLY_BYTES} bytes")
        line, _, self._buffer = self._buffer.partition(b"\n")
        try:
            reply = json.loads(line)
        except ValueError:
            reply = None
        if not isinstance(reply, dict):
            raise CtlConnectionError(f"{self.endpoint.describe()}: not an operator reply: {line[:80]!r}")
        return reply

    def _read(self) -> bytes:
        try:
            return self._sock.recv(65536)
        except TimeoutError:
            raise CtlConnectionError(f"{self.endpoint.describe()}: no reply within "
                                     f"{self._sock.gettimeout():g} s") from None
        except OSError as exc:
            raise CtlConnectionError(f"{self.endpoint.describe()}: {exc.strerror or exc}") from None


def _token(endpoint: CtlEndpoint) -> str:
    assert endpoint.token_file is not None
    try:
        return read_secret(endpoint.token_file).decode("utf-8", "replace")
    except AccessError as exc:  # the daemon's own rules: a token others can read is not a secret
        raise CtlConnectionError(str(exc)) from None


def _connect(endpoint: CtlEndpoint, timeout_s: float) -> socket.socket:
    try:
        if endpoint.tcp is not None:
            return socket.create_connection(endpoint.tcp, timeout=timeout_s)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(timeout_s)
        try:
            sock.connect(str(endpoint.socket_path))
        except BaseException:
            sock.close()
            raise
        return sock
    except FileNotFoundError:
        raise CtlConnectionError(f"no operator socket at {endpoint.socket_path}: is `aet-run --operator` running "
                                 "(or does it serve another path: --socket PATH)?") from None
    except ConnectionRefusedError:
        hint = "nothing listens" if endpoint.tcp is not None else "the daemon that made it is gone"
        raise CtlConnectionError(f"{endpoint.describe()}: connection refused ({hint})") from None
    except PermissionError:
        raise CtlConnectionError(f"{endpoint.describe()}: permission denied (the socket serves only the user "
                                 "running aet-run)") from None
    except OSError as exc:
        raise CtlConnectionError(f"{endpoint.describe()}: cannot connect: {exc.strerror or exc}") from None
