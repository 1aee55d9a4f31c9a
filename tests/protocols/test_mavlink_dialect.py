"""Every message of the dialect, with random field values: our encode is byte-identical to pymavlink's send,
pymavlink's own parser decodes it to the same values, and frame_size bounds it."""

from __future__ import annotations

import io
import random
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import all as reference

from protocols.mavlink import MavlinkCodec, frame_size

_INT_RANGES = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1), "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1), "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1), "uint8_t_mavlink_version": (0, 255),
}
MESSAGES = sorted(reference.mavlink_map.values(), key=lambda cls: cls.id)


def _scalar(rng: random.Random, ftype: str) -> Any:
    if ftype in ("float", "double"):
        value = rng.uniform(-1e4, 1e4)
        return struct.unpack("<f", struct.pack("<f", value))[0] if ftype == "float" else value
    lo, hi = _INT_RANGES[ftype]
    return rng.randint(lo, hi)


def _values(cls: Any, rng: random.Random) -> dict[str, Any]:
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    values: dict[str, Any] = {}
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if ftype == "char":
            values[name] = "".join(rng.choice("ABCXYZ_019") for _ in range(rng.randint(1, max(1, n)))).encode()
        elif n:
            values[name] = [_scalar(rng, ftype) for _ in range(n)]
        else:
            values[name] = _scalar(rng, ftype)
    return values


@pytest.mark.parametrize("cls", MESSAGES, ids=lambda c: c.msgname)
def test_every_message_round_trips_against_pymavlink(cls: Any) -> None:
    rng = random.Random(cls.id)
    codec = MavlinkCodec(1, 191)
    out = io.BytesIO()
    sender = reference.MAVLink(out, 1, 191)
    receiver = reference.MAVLink(None, 0, 0)
    decoder = MavlinkCodec(0, 0)
    for i in range(3):
        values = _values(cls, rng)
        ours = codec.encode(cls(**values))
        sender.send(cls(**values))
        assert ours == out.getvalue()[-len(ours) :]
        assert len(ours) <= frame_size(cls.msgname)
        theirs = receiver.parse_buffer(ours)
        mine = decoder.feed(ours)
        assert theirs is not None and len(theirs) == len(mine) == 1
        assert theirs[0].get_seq() == mine[0].get_seq() == i
        for name in cls.fieldnames:
            assert mine[0].format_attr(name) == theirs[0].format_attr(name), name
            sent = values[name].decode() if isinstance(values[name], bytes) else values[name]
            assert mine[0].format_attr(name) == sent, name
    assert decoder.counters.frames == 3 and decoder.counters.lost == 0
