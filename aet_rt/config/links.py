"""Link specifications (``serial:/dev/ttyUSB0``, ``pty:/tmp/aet/servo``, ``memory:servo_bus``, ``udp:0.0.0.0:14550``).

Only the syntax is checked here; opening the link is the transport layer's job.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class LinkKind(enum.StrEnum):
    SERIAL = "serial"  # a real UART / USB-serial adapter: has a baud rate
    PTY = "pty"  # a pseudo-terminal path (HIL emulators); carries a nominal baud for wire-time budgets
    MEMORY = "memory"  # an in-process link by name (simulation and tests)
    UDP = "udp"  # bind and listen on host:port (learns the peer from the first datagram)
    UDPOUT = "udpout"  # send to host:port
    TCP = "tcp"  # connect to host:port


BYTE_STREAM_KINDS = frozenset({LinkKind.SERIAL, LinkKind.PTY, LinkKind.MEMORY})
NETWORK_KINDS = frozenset({LinkKind.UDP, LinkKind.UDPOUT, LinkKind.TCP})


@dataclass(frozen=True, slots=True)
class LinkSpec:
    kind: LinkKind
    target: str  # device path, link name, or host
    port: int | None = None  # network kinds only

    def __str__(self) -> str:
        return f"{self.kind}:{self.target}" + (f":{self.port}" if self.port is not None else "")


def parse_link(spec: str) -> LinkSpec:
    """Parse a link string; raise ``ValueError`` with the reason (pydantic turns it into a located issue)."""
    kind_text, sep, rest = spec.partition(":")
    if not sep or not rest:
        raise ValueError(f"link {spec!r} must look like 'kind:target' (kinds: {', '.join(k for k in LinkKind)})")
    try:
        kind = LinkKind(kind_text)
    except ValueError:
        raise ValueError(f"unknown link kind {kind_text!r} (allowed: {', '.join(k for k in LinkKind)})") from None
    if kind in NETWORK_KINDS:
        host, sep, port_text = rest.rpartition(":")
        if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
            raise ValueError(f"{kind} link {spec!r} must be '{kind}:host:port' with port 1..65535")
        return LinkSpec(kind, host, int(port_text))
    if kind in (LinkKind.SERIAL, LinkKind.PTY) and not rest.startswith("/"):
        raise ValueError(f"{kind} link {spec!r} needs an absolute device path")
    if kind is LinkKind.MEMORY and not rest.replace("_", "").replace("-", "").replace(".", "").isalnum():
        raise ValueError(f"memory link name {rest!r} may use letters, digits, '_', '-' and '.' only")
    return LinkSpec(kind, rest)
