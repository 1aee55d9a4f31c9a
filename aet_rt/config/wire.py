"""Bytes-per-frame and wire-time arithmetic the bus budget needs.

TEMPORARY local copy, written to the exact names of ``protocols.sts.wire`` and ``protocols.mavlink.frame_size``
(being written on the ``sts`` / ``mav`` branches) from the facts in PROTOCOLS.md. When those land, this module
should re-export them instead; tests/config/test_budget.py pins the PROTOCOLS.md reference figures either way.
"""

from __future__ import annotations

from functools import cache

BITS_PER_BYTE = 10  # UART 8N1: start + 8 data + stop
STS_HEADER = 6  # FF FF ID LEN INST/ERR ... CHK: everything but the parameters / data


def instruction_size(n_params: int) -> int:
    return STS_HEADER + n_params


def status_size(n_data: int) -> int:
    return STS_HEADER + n_data


def sync_write_size(n_servos: int, data_len: int) -> int:
    return instruction_size(2 + n_servos * (1 + data_len))  # addr, L, then id + L bytes per servo


def sync_read_request_size(n_servos: int) -> int:
    return instruction_size(2 + n_servos)  # addr, L, id1..idn


def sync_read_reply_size(n_servos: int, data_len: int) -> int:
    return n_servos * status_size(data_len)


def wire_time_s(n_bytes: int, baud: int) -> float:
    return n_bytes * BITS_PER_BYTE / baud


def return_delay_s(register_value: int) -> float:
    return register_value * 2e-6


def sync_cycle_time_s(n_servos: int, write_len: int, read_len: int, baud: int, return_delay_s: float = 0.0) -> float:
    n_bytes = sync_write_size(n_servos, write_len) + sync_read_request_size(n_servos)
    n_bytes += sync_read_reply_size(n_servos, read_len)
    return wire_time_s(n_bytes, baud) + n_servos * return_delay_s


# WitMotion
WIT_FRAME_SIZE = 11  # 55 TT D0..D7 SUM


def modbus_read_request_size() -> int:
    return 8  # addr fn reg(2) count(2) crc(2)


def modbus_read_reply_size(n_registers: int) -> int:
    return 5 + 2 * n_registers  # addr fn bytecount data crc(2)


MODBUS_SILENCE_CHARS = 3.5  # RTU inter-frame gap


# MAVLink 2
MAVLINK2_OVERHEAD = 12  # 10 header + 2 CRC
MAVLINK2_SIGNATURE = 13


@cache
def _payload_sizes() -> dict[str, int]:
    from pymavlink.dialects.v20 import common

    return {cls.msgname: int(cls.unpacker.size) for cls in common.mavlink_map.values()}


def mavlink_message_names() -> frozenset[str]:
    return frozenset(_payload_sizes())


def frame_size(message_name: str, signed: bool) -> int:
    """Largest MAVLink 2 frame of ``message_name`` (payload with extensions, untruncated); KeyError if unknown."""
    return _payload_sizes()[message_name] + MAVLINK2_OVERHEAD + (MAVLINK2_SIGNATURE if signed else 0)
