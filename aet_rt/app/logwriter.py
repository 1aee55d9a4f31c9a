"""The event log's writer: lines queued by the control loop, written, flushed and fsynced by a thread of their own.

A write on the loop would freeze the 1 kHz tasks behind a stalled stdout pipe or a slow disk, and its OSError
would land in whichever task wrote (the failsafe monitor's, halfway through its events). So the loop only offers
a line to a bounded queue (:meth:`LogWriter.offer` never blocks: a full queue refuses it, and the caller counts
it), and the writer thread writes whatever is queued as soon as it is, then flushes to the OS (a SIGKILL loses
only what is still queued) and fsyncs a regular file at most once per ``fsync_period_s`` (what a power loss may
take). The first write error (ENOSPC, EIO, a closed pipe) stops the log for good, reported once; the daemon goes on.

The queue and its thread (:class:`QueueWriter`) are not the log's own: the flight recorder hands its batches of
messages to another instance with an MCAP sink (:mod:`aet_rt.app.recording`).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import queue
import stat
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Protocol, TextIO

DRAIN_TIMEOUT_S = 2.0  # at stop: how long a stalled output may hold the queued lines before they are given up
_STOP = object()


class LogFileRefused(PermissionError):
    """The log file's path is a symlink and ``logging.follow_symlinks`` is off."""


def open_log_file(path: Path, *, follow_symlinks: bool = False) -> TextIO:
    """Open (truncate or create, 0640) the log file; a symlink is refused unless ``follow_symlinks``."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC | (0 if follow_symlinks else os.O_NOFOLLOW)
    try:
        fd = os.open(path, flags, 0o640)
    except OSError as exc:
        if exc.errno == errno.ELOOP and not follow_symlinks:
            raise LogFileRefused(f"{path} is a symlink (to {os.readlink(path)}): refused (give the real path, or "
                                 "set logging.follow_symlinks: true)") from None
        raise
    return os.fdopen(fd, "w", encoding="utf-8")


def report_failure(message: str) -> None:
    print(f"aet-run: {message}", file=sys.stderr, flush=True)


class Sink(Protocol):
    """Where a :class:`QueueWriter`'s thread puts what the loop queued (its own thread calls all three)."""

    def write(self, items: list[object]) -> int:
        """Write ``items`` (hand them to the OS); returns how many were written. OSError/ValueError: failed."""
        ...

    def sync(self) -> None:
        """Make what was written durable (an fsync; the recorder's chunk end), at most once per sync period."""
        ...

    def close(self) -> None:
        """The writer stops: write whatever the sink still holds."""
        ...


class QueueWriter:
    """A bounded queue of items and the thread that writes them to a :class:`Sink` (started at the first item,
    stopped by :meth:`drain`; a later item starts it again). The event log's lines and the flight recorder's
    batches share it."""

    def __init__(self, sink: Sink, *, now: Callable[[], float], queue_items: int = 10000,
                 sync_period_s: float | None = 0.1, on_failure: Callable[[str], None] = report_failure,
                 what: str = "log", unit: str = "lines", stopped: str = "logging stopped",
                 name: str = "aet-log-writer") -> None:
        self.sink, self._now = sink, now
        self._unit, self._stopped = unit, stopped
        self.sync_period_s = sync_period_s
        self._on_failure, self._what, self._name = on_failure, what, name
        self._queue: queue.Queue[object] = queue.Queue(maxsize=queue_items)
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.failure: str | None = None  # why the writer stopped
        self.written = 0  # items handed to the OS
        self.syncs = 0

    def offer(self, item: object, wait_s: float = 0.0) -> bool:
        """Queue ``item`` if there is room and the writer has not failed; never blocks (unless told to wait for
        room up to ``wait_s``: at stop, off the control loop's path)."""
        if self.failure is not None:
            return False
        self._start()
        try:
            if wait_s > 0.0:
                self._queue.put(item, timeout=wait_s)
            else:
                self._queue.put_nowait(item)
        except queue.Full:
            return False
        return True

    def drain(self, timeout_s: float = DRAIN_TIMEOUT_S) -> bool:
        """Write everything queued, sync, stop the thread; False if the output stayed stalled past ``timeout_s``."""
        with self._lock:
            thread, self._thread = self._thread, None
        if thread is None:
            return True
        if self.failure is not None:
            return False
        try:
            self._queue.put(_STOP, timeout=timeout_s)
        except queue.Full:
            return False
        thread.join(timeout_s)
        if thread.is_alive():
            self._fail(f"{self._what} output stalled: {self._queue.qsize()} {self._unit} not written at stop")
            return False
        return True

    def _start(self) -> None:
        if self._thread is not None:
            return
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
                self._thread.start()

    def _run(self) -> None:
        synced_at, unsynced = self._now(), False
        while True:
            try:
                first = self._queue.get(timeout=self._until_sync(synced_at) if unsynced else None)
            except queue.Empty:
                first = None  # nothing new, but a sync is due
            batch = [] if first is None else [first]
            with contextlib.suppress(queue.Empty):
                while len(batch) < 1024:
                    batch.append(self._queue.get_nowait())
            stop = _STOP in batch
            items = [item for item in batch if item is not _STOP]
            try:
                if items:
                    self.written += self.sink.write(items)
                    unsynced = True
                if unsynced and (stop or self._now() - synced_at >= (self.sync_period_s or 0.0)):
                    self.sink.sync()
                    self.syncs += 1
                    synced_at, unsynced = self._now(), False
                if stop:
                    self.sink.close()
            except (OSError, ValueError, RuntimeError) as exc:  # ValueError: output closed; RuntimeError: a library's
                self._fail(f"{self._what} write failed ({_describe(exc)}): {self._stopped}; flight and failsafes go on")
                return
            if stop:
                return

    def _until_sync(self, synced_at: float) -> float | None:
        if self.sync_period_s is None:
            return None
        return max(0.0, synced_at + self.sync_period_s - self._now())

    def _fail(self, message: str) -> None:
        if self.failure is None:
            self.failure = message
            self._on_failure(message)


class TextSink:
    """Lines to a text stream, flushed to the OS after each batch; fsync for a regular file only."""

    def __init__(self, out: TextIO, sync: Callable[[int], None] = os.fsync) -> None:
        self.out, self._sync = out, sync
        self.fd = _regular_file_fd(out)
        self.fsyncs = 0

    def write(self, items: list[object]) -> int:
        lines = [item for item in items if isinstance(item, str)]
        self.out.write("".join(lines))
        self.out.flush()
        return len(lines)

    def sync(self) -> None:
        if self.fd is not None:
            self._sync(self.fd)
            self.fsyncs += 1

    def close(self) -> None:
        return None


class LogWriter(QueueWriter):
    """The event log's writer: lines to ``out``, fsynced at most once per ``fsync_period_s`` (None: never)."""

    def __init__(self, out: TextIO, *, now: Callable[[], float], queue_lines: int = 10000,
                 fsync_period_s: float | None = 0.1, on_failure: Callable[[str], None] = report_failure,
                 sync: Callable[[int], None] = os.fsync) -> None:
        self.text = TextSink(out, sync)
        if fsync_period_s is None:
            self.text.fd = None  # never fsync
        period = None if fsync_period_s is None or self.text.fd is None else fsync_period_s
        super().__init__(self.text, now=now, queue_items=queue_lines, sync_period_s=period, on_failure=on_failure)
        self.out = out
        self.fsync_period_s = fsync_period_s

    @property
    def fsyncs(self) -> int:
        return self.text.fsyncs


def _regular_file_fd(out: TextIO) -> int | None:
    """The descriptor to fsync: a regular file's (a pipe, a tty or an in-memory stream has none to sync)."""
    try:
        fd = out.fileno()
        return fd if stat.S_ISREG(os.fstat(fd).st_mode) else None
    except (OSError, ValueError, AttributeError):
        return None


def _describe(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.errno is not None:
        return f"{errno.errorcode.get(exc.errno, exc.errno)}: {exc.strerror}"
    return str(exc)


class EventLogHandler(logging.Handler):
    """Library log records (``aet_rt.*``: a link lost, a UDP peer learned) as lines of the event log."""

    def __init__(self, write: Callable[[str, str], None]) -> None:
        super().__init__()
        self._write = write

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self._write(f"{record.name}: {record.getMessage()}", record.levelname)
        except Exception:  # a bad format string in a record must not reach the caller
            self.handleError(record)
