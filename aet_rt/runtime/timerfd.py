"""CLOCK_MONOTONIC timerfd: ``os.timerfd_*`` on Python ≥ 3.13, ctypes on libc before."""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
import time

from aet_rt.runtime.errors import TickSourceError

_TFD_TIMER_ABSTIME = 1
_NS = 1_000_000_000


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


def _timespec(ns: int) -> _Timespec:
    sec, nsec = divmod(ns, _NS)
    return _Timespec(sec, nsec)


def _libc() -> ctypes.CDLL:
    name = ctypes.util.find_library("c")
    try:
        lib = ctypes.CDLL(name, use_errno=True)
        lib.timerfd_create.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.timerfd_settime.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    except (OSError, AttributeError) as exc:
        raise TickSourceError(f"timerfd is not available on this system: {exc}") from exc
    return lib


def create_monotonic() -> int:
    """A non-blocking, close-on-exec CLOCK_MONOTONIC timerfd."""
    if sys.platform != "linux":
        raise TickSourceError(f"timerfd needs Linux, this is {sys.platform}")
    if sys.version_info >= (3, 13):
        return os.timerfd_create(time.CLOCK_MONOTONIC, flags=os.TFD_NONBLOCK | os.TFD_CLOEXEC)
    fd = int(_libc().timerfd_create(time.CLOCK_MONOTONIC, os.O_NONBLOCK | os.O_CLOEXEC))
    if fd < 0:
        err = ctypes.get_errno()
        raise TickSourceError(err, f"timerfd_create: {os.strerror(err)}")
    return fd


def arm_absolute(fd: int, first_ns: int, period_ns: int) -> None:
    """Expire first at absolute CLOCK_MONOTONIC ``first_ns``, then every ``period_ns`` (kernel keeps the grid)."""
    if sys.version_info >= (3, 13):
        os.timerfd_settime_ns(fd, flags=os.TFD_TIMER_ABSTIME, initial=first_ns, interval=period_ns)
        return
    spec = _Itimerspec(_timespec(period_ns), _timespec(first_ns))
    if _libc().timerfd_settime(fd, _TFD_TIMER_ABSTIME, ctypes.byref(spec), None) != 0:
        err = ctypes.get_errno()
        raise TickSourceError(err, f"timerfd_settime: {os.strerror(err)}")
