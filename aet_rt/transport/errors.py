"""Errors of the transport layer. Each also subclasses the builtin a caller would naturally catch."""

from __future__ import annotations


class TransportError(Exception):
    """Base of every transport error."""


class LinkClosed(TransportError, ConnectionError):
    """The link is closed (locally, by the peer, or lost); ``reason`` says which."""

    def __init__(self, link: str, reason: str) -> None:
        self.link = link
        self.reason = reason
        super().__init__(f"{link}: link closed ({reason})")


class OpenFailed(TransportError, OSError):
    """A link could not be opened: ``port`` names it, ``reason`` says why, ``errno`` is kept when known."""

    def __init__(self, port: str, reason: str, errno: int | None = None) -> None:
        self.port = port
        self.reason = reason
        super().__init__(f"{port}: cannot open: {reason}")
        # OSError.errno is writable; keep the OS code so callers can test ENOENT/EACCES/EBUSY.
        self.errno = errno


class SpecError(TransportError, ValueError):
    """A link spec string is malformed: ``part`` is the offending piece, ``reason`` why."""

    def __init__(self, spec: str, part: str, reason: str) -> None:
        self.spec = spec
        self.part = part
        self.reason = reason
        super().__init__(f"bad link spec {spec!r}: {part!r}: {reason}")


class ConcurrentRead(TransportError, RuntimeError):
    """Two coroutines tried to read the same link at once (a link has one reader: its driver)."""

    def __init__(self, link: str) -> None:
        self.link = link
        super().__init__(f"{link}: read() called while another read() is waiting")
