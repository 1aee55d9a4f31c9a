"""The daemon's event log: every transition, refusal and scheduler fault, one line each, off the loop."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TextIO

from aet_rt.app.logwriter import LogWriter
from aet_rt.runtime import Clock, RealClock

_LEVELS = {"DEBUG": 10, "INFO": 20, "WARNING": 30, "ERROR": 40}


@dataclass
class EventLog:
    """Every transition, refusal and scheduler fault, one line each, on the daemon's clock.

    Lines below ``level`` are not logged. The rest go through a :class:`LogWriter` (off the loop: a write never
    blocks and never raises); a line the full queue refuses is dropped and counted, and the next line that fits
    is preceded by ``N log lines dropped``. :meth:`flush` writes everything queued.
    """

    out: TextIO
    clock: Clock
    lines: int = 0
    origin: float = field(default=math.nan)
    level: str = "INFO"
    writer: LogWriter | None = None
    dropped: int = 0  # lines refused by a full queue or a failed log, in all
    _unreported: int = 0  # dropped since the last "dropped" line
    tap: Callable[[str, str], None] | None = None  # sees every line logged, (level, text): the flight recorder

    def __post_init__(self) -> None:
        if self.writer is None:
            self.writer = LogWriter(self.out, now=RealClock.now)

    def write(self, text: str, level: str = "INFO") -> None:
        if _LEVELS[level] < _LEVELS[self.level]:
            return
        if self.tap is not None:
            self.tap(level, text)
        now = self.clock.now()
        if math.isnan(self.origin):
            self.origin = now  # times are seconds since the daemon started
        self.lines += 1
        stamp = f"[{now - self.origin:9.3f}s] "
        if self._unreported and self._offer(f"{stamp}{self._unreported} log lines dropped\n"):
            self._unreported = 0
        if self._unreported or not self._offer(f"{stamp}{text}\n"):
            self._unreported += 1
            self.dropped += 1

    def _offer(self, line: str) -> bool:
        assert self.writer is not None
        return self.writer.offer(line)

    def flush(self) -> None:
        """Write every queued line (the dropped-lines note included) and stop the writer until the next line."""
        assert self.writer is not None
        stamp = f"[{self.clock.now() - self.origin:9.3f}s] "
        if self._unreported and self._offer(f"{stamp}{self._unreported} log lines dropped\n"):
            self._unreported = 0
        self.writer.drain()

    @property
    def failure(self) -> str | None:
        """Why the log stopped (a write error), or None."""
        return None if self.writer is None else self.writer.failure
