"""MAVLink 2 for the flight board: a sans-I/O codec over pymavlink's generated ``all`` dialect.

``MavlinkCodec`` decodes and encodes one link; ``MavlinkDissector`` turns a capture into JSON-ready records;
``frame_size`` gives the wire size a bus-budget check needs. Typical use by a link's owner::

    link = MavlinkCodec(1, 191, signing=SigningPolicy(key, link_id=0, timestamp=clock.mavlink_timestamp))
    wire = link.encode(build_message("SET_ATTITUDE_TARGET", time_boot_ms=t_ms, target_system=1,
                                     target_component=1, type_mask=0x07, q=[1, 0, 0, 0], body_roll_rate=0,
                                     body_pitch_rate=0, body_yaw_rate=0, thrust=0.55))
    for msg in link.feed(received):      # typed pymavlink messages; never raises
        ...
    link.counters.lost, link.counters.checksum_errors, link.counters.signature_failures

Messages are pymavlink message objects (``dialect.MAVLink_heartbeat_message`` etc.).
"""

from protocols.mavlink.budget import link_load, wire_time_s
from protocols.mavlink.codec import MavlinkCodec, frame_msgid, x25crc_of
from protocols.mavlink.dialect import (
    MAX_FRAME_LEN,
    dialect,
    frame_size,
    message_class,
    min_frame_size,
    payload_max_len,
)
from protocols.mavlink.dissector import MavlinkDissector, event_record, message_record
from protocols.mavlink.encoding import build_message
from protocols.mavlink.events import (
    MavlinkCounters,
    MavlinkEvent,
    Rejected,
    SignatureRejected,
    UnknownMessage,
)
from protocols.mavlink.signing import MAVLINK_EPOCH_UNIX_S, SigningPolicy, signing_timestamp

__all__ = [
    "MAVLINK_EPOCH_UNIX_S",
    "MAX_FRAME_LEN",
    "MavlinkCodec",
    "MavlinkCounters",
    "MavlinkDissector",
    "MavlinkEvent",
    "Rejected",
    "SignatureRejected",
    "SigningPolicy",
    "UnknownMessage",
    "build_message",
    "dialect",
    "event_record",
    "frame_msgid",
    "frame_size",
    "link_load",
    "message_class",
    "message_record",
    "min_frame_size",
    "payload_max_len",
    "signing_timestamp",
    "wire_time_s",
    "x25crc_of",
]
