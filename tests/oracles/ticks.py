"""The tick sources' two per-wake-up computations written as functions."""

from __future__ import annotations

import math
import os
import sys


def read_expirations(fd: int) -> int:
    """Expirations since the last read of a timerfd (0 if none: a spurious wake-up)."""
    try:
        data = os.read(fd, 8)
    except BlockingIOError:
        return 0
    return int.from_bytes(data, sys.byteorder)


def grid_index(now: float, first: float, period: float) -> int:
    """The index k of the latest grid deadline first + k·period at or before ``now``. The small slack absorbs the
    float error of (first + k·period − first) / period landing just below k."""
    return math.floor((now - first) / period + 1e-6)
