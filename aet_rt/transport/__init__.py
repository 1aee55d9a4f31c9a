"""Transport layer: the only code that awaits I/O. One narrow :class:`ByteStream` interface, several links.

* Drivers take a link from config: ``link = await open_link("serial:/dev/ttyUSB0@1000000")`` (or ``pty:``,
  ``udp:``, ``udpout:``, ``tcp:``, ``memory:``), then ``write``/``drain``/``read`` and ``close``.
* Emulators serve the far end: a :class:`MemoryLink` (``.device``; wire time, impairments, echo, bus) in tests,
  or a :class:`PtyPair` (``.master``; clients open ``.slave_path``) / :class:`UdpLink` / :class:`TcpListener`
  for HIL and vendor tools.
* Every open link is in :func:`open_links` until closed; the test suite fails a test that leaks one.
"""

import importlib
from typing import TYPE_CHECKING

from aet_rt.transport.base import (
    AdmittingStream,
    Arrivals,
    BurstStream,
    ByteStream,
    LinkCounters,
    LinkInfo,
    LinkKind,
    LinkTap,
    ListenableStream,
    receive,
)
from aet_rt.transport.errors import ConcurrentRead, LinkClosed, OpenFailed, SpecError, TransportError
from aet_rt.transport.registry import abort_all, open_links
from aet_rt.transport.spec import BACKENDS, LinkSpec, make_link, open_link, parse_spec

if TYPE_CHECKING:
    from aet_rt.transport.memory import MemoryEndpoint, MemoryLink
    from aet_rt.transport.memory_wire import Direction, Manipulator, drop_all, flip_bit, split_at, split_every
    from aet_rt.transport.net import TcpLink, TcpListener, UdpLink
    from aet_rt.transport.pty import PtyLink, PtyMaster, PtyPair
    from aet_rt.transport.serial_link import LatencyReport, SerialLink, set_ftdi_latency_timer, tune_low_latency
    from aet_rt.transport.unix import PeerCredentials, UnixLink, UnixListener

# The backends are imported when one of their names is first used (as make_link does through BACKENDS): a
# runtime on memory or network links never loads pyserial.
_BACKEND_NAMES = {
    "aet_rt.transport.memory": ("MemoryEndpoint", "MemoryLink"),
    "aet_rt.transport.memory_wire": ("Direction", "Manipulator", "drop_all", "flip_bit", "split_at", "split_every"),
    "aet_rt.transport.net": ("TcpLink", "TcpListener", "UdpLink"),
    "aet_rt.transport.pty": ("PtyLink", "PtyMaster", "PtyPair"),
    "aet_rt.transport.serial_link": ("LatencyReport", "SerialLink", "set_ftdi_latency_timer", "tune_low_latency"),
    "aet_rt.transport.unix": ("PeerCredentials", "UnixLink", "UnixListener"),
}
_MODULE_OF = {name: module for module, names in _BACKEND_NAMES.items() for name in names}

if not TYPE_CHECKING:

    def __getattr__(name: str) -> object:
        module = _MODULE_OF.get(name)
        if module is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value


__all__ = [
    "BACKENDS",
    "AdmittingStream",
    "Arrivals",
    "BurstStream",
    "ByteStream",
    "ConcurrentRead",
    "Direction",
    "LatencyReport",
    "LinkClosed",
    "LinkCounters",
    "LinkInfo",
    "LinkKind",
    "LinkSpec",
    "LinkTap",
    "ListenableStream",
    "Manipulator",
    "MemoryEndpoint",
    "MemoryLink",
    "OpenFailed",
    "PeerCredentials",
    "PtyLink",
    "PtyMaster",
    "PtyPair",
    "SerialLink",
    "SpecError",
    "TcpLink",
    "TcpListener",
    "TransportError",
    "UdpLink",
    "UnixLink",
    "UnixListener",
    "abort_all",
    "drop_all",
    "flip_bit",
    "make_link",
    "open_link",
    "open_links",
    "parse_spec",
    "receive",
    "set_ftdi_latency_timer",
    "split_at",
    "split_every",
    "tune_low_latency",
]
