"""MAVLink 2 for the flight board: a sans-I/O codec over pymavlink's generated ``all`` dialect.

``MavlinkCodec`` decodes and encodes one link; ``Dissector`` turns a capture into JSON-ready records;
``frame_size`` gives the wire size a bus-budget check needs.
"""

from protocols.mavlink.codec import MavlinkCodec, frame_msgid, x25crc_of
from protocols.mavlink.dialect import (
    MAX_FRAME_LEN,
    dialect,
    frame_size,
    message_class,
    min_frame_size,
    payload_max_len,
)
from protocols.mavlink.dissector import Dissector, event_record, message_record
from protocols.mavlink.encoding import build_message
from protocols.mavlink.events import (
    MavlinkCounters,
    MavlinkEvent,
    Rejected,
    SignatureRejected,
    UnknownMessage,
)
from protocols.mavlink.signing import MAVLINK_EPOCH_UNIX_S, SigningConfig, signing_timestamp

__all__ = [
    "MAVLINK_EPOCH_UNIX_S",
    "MAX_FRAME_LEN",
    "Dissector",
    "MavlinkCodec",
    "MavlinkCounters",
    "MavlinkEvent",
    "Rejected",
    "SignatureRejected",
    "SigningConfig",
    "UnknownMessage",
    "build_message",
    "dialect",
    "event_record",
    "frame_msgid",
    "frame_size",
    "message_class",
    "message_record",
    "min_frame_size",
    "payload_max_len",
    "signing_timestamp",
    "x25crc_of",
]
