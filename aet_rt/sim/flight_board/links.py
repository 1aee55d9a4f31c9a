"""The emulated board's MAVLink links (TELEM1 to the companion, TELEM2/USB to a ground station), routed as
ArduPilot's ``MAVLink_routing`` and PX4's forwarding do.

Each :class:`BoardLink` has its own codec (sequence numbers, signing), its own stream intervals (a
SET_MESSAGE_INTERVAL applies to the link it came on) and its own parameter queue. Replies go back on the link a
request came from. A message heard on one link is forwarded, as its bytes, to the other links that should see it:
a broadcast (no target, or target system 0) to all of them; one addressed to another system only to the links
where that system has been heard. Messages addressed to the board itself are not forwarded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from aet_rt.sim.flight_board.streams import Streams
from aet_rt.transport import ByteStream
from protocols.mavlink import MavlinkCodec, SigningPolicy


@dataclass(slots=True)
class BoardLinkCounters:
    sent: int = 0
    received: int = 0
    forwarded_out: int = 0  # frames of other links' peers written here


@dataclass
class BoardLink:
    """One MAVLink link of the board: its stream, codec, stream intervals, pending parameter list."""

    name: str
    stream: ByteStream
    codec: MavlinkCodec
    streams: Streams
    param_queue: list[int] = field(default_factory=list)
    seen: set[tuple[int, int]] = field(default_factory=set)  # (system, component) of the peers heard here
    counters: BoardLinkCounters = field(default_factory=BoardLinkCounters)

    @classmethod
    def make(
        cls,
        name: str,
        stream: ByteStream,
        ids: tuple[int, int],
        streams: Streams,
        signing: SigningPolicy | None,
    ) -> BoardLink:
        return cls(name, stream, MavlinkCodec(ids[0], ids[1], signing=signing), streams)

    def write(self, frame: bytes) -> None:
        if self.stream.is_open:
            self.stream.write(frame)


def target_of(msg: Any) -> tuple[int, int] | None:
    """(target_system, target_component) of an addressed message; None for a broadcast-only one."""
    system = getattr(msg, "target_system", None)
    if system is None:
        return None
    return int(system), int(getattr(msg, "target_component", 0))


def forward_to(links: list[BoardLink], heard_on: BoardLink, msg: Any, own: tuple[int, int]) -> list[BoardLink]:
    """The other links a message heard on ``heard_on`` goes out on (MAVLink routing, as ArduPilot's
    ``MAVLink_routing::find_routes``: a component is addressed by (system, component), 0 meaning all)."""
    target = target_of(msg)
    others = [link for link in links if link is not heard_on]
    if target is None or target[0] == 0:
        return others
    if target == own:
        return []
    system, component = target
    return [
        link for link in others if any(s == system and component in (0, c) for s, c in link.seen)
    ]


def raw_frame(msg: Any) -> bytes:
    """The frame as heard (signature included): forwarded unchanged, as a router does."""
    return bytes(msg.get_msgbuf())
