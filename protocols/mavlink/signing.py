"""MAVLink 2 message signing: the policy of a link, timestamps and a verifying link.

The timestamp is in units of 10 µs since 2015-01-01 00:00 UTC. It is injected (a callable the owner binds to
its clock), never read here. Replay state is kept per (link id, system, component) as the spec requires.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from protocols.errors import EncodeError
from protocols.mavlink.dialect import MAVLink, message_class

MAVLINK_EPOCH_UNIX_S = 1_420_070_400
"""2015-01-01T00:00:00Z as a Unix time."""
TICKS_PER_S = 100_000
NEW_STREAM_WINDOW = 60 * TICKS_PER_S
"""A stream never seen before is accepted if its timestamp is at most one minute behind ours (spec)."""


def signing_timestamp(unix_time_s: float) -> int:
    """Convert a Unix time in seconds to a MAVLink signing timestamp (10 µs ticks since 2015)."""
    return max(0, int((unix_time_s - MAVLINK_EPOCH_UNIX_S) * TICKS_PER_S))


@dataclass(frozen=True, slots=True)
class SigningPolicy:
    """Signing policy of one link.

    ``timestamp`` returns the current signing timestamp (see :func:`signing_timestamp`). With
    ``require_signed`` unsigned frames are refused except the message names in ``allow_unsigned``
    (e.g. ``RADIO_STATUS`` injected by a radio that cannot sign).
    """

    secret_key: bytes
    link_id: int
    timestamp: Callable[[], int]
    require_signed: bool = True
    allow_unsigned: frozenset[str] = field(default_factory=frozenset)
    sign_outgoing: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.secret_key, bytes | bytearray) or len(self.secret_key) != 32:
            raise EncodeError("secret_key", "<redacted>", "must be 32 bytes")
        if not 0 <= self.link_id <= 255:
            raise EncodeError("link_id", self.link_id, "must be 0..255")
        for name in self.allow_unsigned:
            message_class(name)

    def allowed_ids(self) -> frozenset[int]:
        return frozenset(int(message_class(name).id) for name in self.allow_unsigned)


class VerifyingLink(MAVLink):  # type: ignore[misc]
    """pymavlink's parser with signature verification done in the spec's order.

    pymavlink records a stream's timestamp before checking the signature, so one forged frame with a far
    future timestamp would lock the genuine stream out; and it lets a frame whose signature failed through
    whenever the unsigned policy allows its id. Here pymavlink's check runs as it is, a failure is undone, and
    a signed frame that fails is never accepted. ``rejection`` tells the codec why the last frame was refused.
    """

    def __init__(self, src_system: int, src_component: int, signing: SigningPolicy | None) -> None:
        super().__init__(None, src_system, src_component)
        self.robust_parsing = True
        self.rejection: str | None = None
        self.policy = signing
        # One parse step over the buffered bytes. parse_char() wraps this step with bookkeeping the codec does
        # itself (byte/packet totals, callbacks, buffer reset); calling the step directly keeps the decode
        # path at pymavlink's own speed. Falls back to the public call if a pymavlink version renames it.
        step = getattr(self, "_MAVLink__parse_char_legacy", None)
        self.next_message: Callable[[], Any] = step if callable(step) else lambda: self.parse_char(b"")
        self._unsigned_ok: frozenset[int] | None = None
        if signing is not None:
            self.signing.secret_key = bytes(signing.secret_key)
            self.signing.link_id = signing.link_id
            self.signing.sign_outgoing = signing.sign_outgoing
            self._unsigned_ok = signing.allowed_ids() if signing.require_signed else None
            self.signing.allow_unsigned_callback = self._allow_unsigned

    def sync_clock(self) -> None:
        """Advance the signing timestamp to the injected clock (it never goes backwards)."""
        if self.policy is not None:
            self.signing.timestamp = max(int(self.signing.timestamp), int(self.policy.timestamp()))

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        """pymavlink's own check (digest, replay, new-stream window), undone when it fails.

        pymavlink records the stream's timestamp before it compares the digest; a refused frame must leave no
        trace, so the stream's entry is put back as it was. The reason is told from the frame's timestamp.
        """
        signing: Any = self.signing
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = signing.stream_timestamps.get(stream)
        if super().check_signature(msgbuf, srcSystem, srcComponent):
            return True
        if last is None:
            signing.stream_timestamps.pop(stream, None)
        else:
            signing.stream_timestamps[stream] = last
        stamp = int.from_bytes(msgbuf[-12:-6], "little")
        if last is not None and stamp <= last:
            self.rejection = "replay"
        elif last is None and stamp + NEW_STREAM_WINDOW < signing.timestamp:
            self.rejection = "stale_stream"
        else:
            self.rejection = "bad_signature"
        return False

    def _allow_unsigned(self, _mav: object, msgid: int) -> bool:
        if self.rejection is not None:
            return False
        if self._unsigned_ok is None or msgid in self._unsigned_ok:
            return True
        self.rejection = "unsigned"
        return False
