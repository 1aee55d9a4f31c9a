"""Wire-time arithmetic for the STS bus (UART 8N1: 10 bit times per byte).

Sizes are whole frames: ``FF FF ID LEN INST/ERR … CHK`` is 6 bytes plus parameters or data. Used by the
config's bus-budget check; a frame that cannot exist (LEN > 255) raises :class:`EncodeError`.
"""

from __future__ import annotations

from protocols.errors import EncodeError

BITS_PER_BYTE = 10
_OVERHEAD = 6  # FF FF ID LEN INST/ERR CHK
_MAX_LEN = 0xFF


def _count(argument: str, value: int, lo: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise EncodeError(argument, value, f"must be an int >= {lo}")
    return value


def _frame_size(n_params: int, argument: str) -> int:
    if n_params + 2 > _MAX_LEN:
        raise EncodeError(argument, n_params, f"LEN {n_params + 2} > {_MAX_LEN}: no such frame")
    return _OVERHEAD + n_params


def instruction_size(n_params: int) -> int:
    """Bytes of an instruction packet with ``n_params`` parameters."""
    return _frame_size(_count("n_params", n_params), "n_params")


def status_size(n_data: int) -> int:
    """Bytes of a status packet carrying ``n_data`` data bytes."""
    return _frame_size(_count("n_data", n_data), "n_data")


def sync_write_size(n_servos: int, data_len: int) -> int:
    """SYNC_WRITE of ``data_len`` bytes to each of ``n_servos``: addr, L, then ID + data per servo."""
    n = _count("n_servos", n_servos, 1)
    length = _count("data_len", data_len, 1)
    return _frame_size(2 + n * (length + 1), "n_servos")


def sync_read_request_size(n_servos: int) -> int:
    """SYNC_READ request: addr, L, then one ID per servo."""
    return _frame_size(2 + _count("n_servos", n_servos, 1), "n_servos")


def sync_read_reply_size(n_servos: int, data_len: int) -> int:
    """All replies to a SYNC_READ: one status packet per servo."""
    return _count("n_servos", n_servos, 1) * status_size(_count("data_len", data_len, 1))


def wire_time_s(n_bytes: int, baud: float) -> float:
    """Seconds to clock ``n_bytes`` onto the wire at ``baud``."""
    if not baud > 0:
        raise EncodeError("baud", baud, "must be > 0")
    return _count("n_bytes", n_bytes) * BITS_PER_BYTE / baud


def return_delay_s(register_value: int) -> float:
    """Return delay register (addr 7) → seconds (2 µs units)."""
    return _count("register_value", register_value) * 2e-6


def sync_cycle_time_s(n_servos: int, write_len: int, read_len: int, baud: float, return_delay_s: float = 0.0) -> float:
    """One control cycle: SYNC_WRITE + SYNC_READ request + every reply, plus each servo's return delay.

    Bus turnaround beyond the return delay and USB-serial latency are not included."""
    if not return_delay_s >= 0.0:
        raise EncodeError("return_delay_s", return_delay_s, "must be >= 0")
    n_bytes = (
        sync_write_size(n_servos, write_len)
        + sync_read_request_size(n_servos)
        + sync_read_reply_size(n_servos, read_len)
    )
    return wire_time_s(n_bytes, baud) + n_servos * return_delay_s
