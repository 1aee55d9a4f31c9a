"""The protocol layer's bytes-per-frame and wire-time facts, gathered for the bus budget.

Everything here comes from ``protocols/`` (the single source of frame sizes); this module only names the few
extra facts the budget needs (Modbus RTU silences) and adapts names.
"""

from __future__ import annotations

from functools import cache

from protocols.mavlink import dialect as _mavlink_dialect
from protocols.mavlink import frame_size
from protocols.sts.wire import (
    BITS_PER_BYTE,
    instruction_size,
    return_delay_s,
    status_size,
    sync_cycle_time_s,
    sync_read_reply_size,
    sync_read_request_size,
    sync_write_size,
    wire_time_s,
)
from protocols.witmotion.commands import OUTPUT_RATE_HZ, BaudRate
from protocols.witmotion.frames import FRAME_SIZE as WIT_FRAME_SIZE
from protocols.witmotion.modbus import ReadRequest

__all__ = [
    "BITS_PER_BYTE",
    "MODBUS_SILENCE_CHARS",
    "WIT_BAUDS",
    "WIT_FRAME_SIZE",
    "WIT_OUTPUT_RATES_HZ",
    "frame_size",
    "instruction_size",
    "mavlink_message_names",
    "modbus_read_reply_size",
    "modbus_read_request_size",
    "return_delay_s",
    "status_size",
    "sync_cycle_time_s",
    "sync_read_reply_size",
    "sync_read_request_size",
    "sync_write_size",
    "wire_time_s",
]

MODBUS_SILENCE_CHARS = 3.5  # RTU inter-frame gap, in character times
WIT_BAUDS: tuple[int, ...] = tuple(sorted(b.bits_per_second for b in BaudRate))
WIT_OUTPUT_RATES_HZ: tuple[float, ...] = tuple(sorted(OUTPUT_RATE_HZ))


def modbus_read_request_size(start: int = 0x34, count: int = 1) -> int:
    return len(ReadRequest(0x50, start, count).encode())


def modbus_read_reply_size(n_registers: int) -> int:
    return int(ReadRequest(0x50, 0x34, n_registers).response_size)


@cache
def mavlink_message_names() -> frozenset[str]:
    return frozenset(str(cls.msgname) for cls in _mavlink_dialect.mavlink_map.values())
