"""Time and scheduling core: clocks (real | virtual), tick sources, the rate scheduler, RT privileges, offload.

* ``Clock`` is the one place time is read (``now``, ``sleep``, ``sleep_until``, ``timeout``, ``wait_for``).
  ``RealClock`` is CLOCK_MONOTONIC; ``VirtualClock`` runs on ``VirtualTimeLoop``, which jumps to the next timer
  whenever it would block (``run_virtual`` / ``testing.virtual_test`` for tests).
* ``Scheduler`` runs a ``TaskSpec`` table on one master tick: ``TimerfdTick`` (CLOCK_MONOTONIC timerfd on
  ``loop.add_reader``, optional lead + spin) on the real clock, ``VirtualTick`` on virtual time. Late ticks are
  skipped and counted; statistics are fixed-size histograms (``snapshot()``, ``reset_window()``); timing faults are
  ``SchedulerEvent`` data passed to ``on_event``.
* ``request_realtime`` asks for SCHED_FIFO, mlockall, CPU affinity and a cpu_dma_latency bound, and reports what it got.
* ``ProcessOffload`` (spawn process pool) and ``SliceRunner`` (generator steps between ticks) keep heavy work off
  the tick.
"""

from aet_rt.runtime.clock import Clock, RealClock, VirtualClock
from aet_rt.runtime.errors import RuntimeLayerError, TaskSpecError, TickSourceError, VirtualTimeError
from aet_rt.runtime.events import (
    SchedulerEvent,
    SideTaskFailed,
    TaskDisabled,
    TaskFailed,
    TaskOverrun,
    TaskShed,
    TicksSkipped,
)
from aet_rt.runtime.offload import ProcessOffload, SliceRunner
from aet_rt.runtime.rt import Grant, RealtimeReport, drop_realtime, request_realtime
from aet_rt.runtime.scheduler import IdleWork, Scheduler, TaskContext, TaskSpec, default_tick
from aet_rt.runtime.scheduler_stats import SchedulerSnapshot
from aet_rt.runtime.stats import LogHistogram, Percentiles, TaskSnapshot, TaskStats
from aet_rt.runtime.ticks import TickSource, TimerfdTick, VirtualTick
from aet_rt.runtime.virtual import VirtualTimeLoop, new_virtual_loop, run_virtual

__all__ = [
    "Clock",
    "Grant",
    "IdleWork",
    "LogHistogram",
    "Percentiles",
    "ProcessOffload",
    "RealClock",
    "RealtimeReport",
    "RuntimeLayerError",
    "Scheduler",
    "SchedulerEvent",
    "SchedulerSnapshot",
    "SideTaskFailed",
    "SliceRunner",
    "TaskContext",
    "TaskDisabled",
    "TaskFailed",
    "TaskOverrun",
    "TaskShed",
    "TaskSnapshot",
    "TaskSpec",
    "TaskSpecError",
    "TaskStats",
    "TickSource",
    "TickSourceError",
    "TicksSkipped",
    "TimerfdTick",
    "VirtualClock",
    "VirtualTick",
    "VirtualTimeError",
    "VirtualTimeLoop",
    "default_tick",
    "drop_realtime",
    "new_virtual_loop",
    "request_realtime",
    "run_virtual",
]
