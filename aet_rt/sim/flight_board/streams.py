"""Telemetry stream intervals per message id, with SET_MESSAGE_INTERVAL semantics (µs; 0 default; -1 off)."""

from __future__ import annotations

from typing import Any

from protocols.mavlink import dialect

D: Any = dialect


def message_name(msgid: int) -> str | None:
    cls = D.mavlink_map.get(msgid)
    return None if cls is None else str(cls.msgname)


class Streams:
    """Which messages stream at which interval, and when each is next due (no catch-up after a late tick)."""

    MIN_INTERVAL_S = 0.001  # the board's master tick: faster requests are served at 1 kHz

    def __init__(self, defaults: dict[str, float | None], streamable: set[str]) -> None:
        self._streamable = {self._id(n) for n in streamable}
        self._defaults = {i: v for i, v in ((self._id(n), v) for n, v in defaults.items()) if i in self._streamable}
        self._interval = dict(self._defaults)
        self._due: dict[int, float] = {}
        self._active: list[tuple[int, float, str]] | None = None  # (id, interval, name) in id order: due()'s table

    @staticmethod
    def _id(name: str) -> int:
        return int(getattr(D, f"MAVLINK_MSG_ID_{name}"))

    def set_interval(self, msgid: int, interval_us: float) -> bool:
        """Apply a request; False (nothing changed) for a message the board cannot stream or a bad interval."""
        if msgid not in self._streamable or interval_us != interval_us or interval_us < -1:
            return False
        if interval_us == 0:
            self._interval[msgid] = self._defaults.get(msgid)
        elif interval_us == -1:
            self._interval[msgid] = None
        else:
            self._interval[msgid] = max(self.MIN_INTERVAL_S, interval_us * 1e-6)
        self._due.pop(msgid, None)
        self._active = None
        return True

    def interval_us(self, msgid: int) -> int | None:
        """MESSAGE_INTERVAL's value: µs, -1 if off; None for a message the board does not have."""
        if msgid not in self._streamable:
            return None
        interval = self._interval.get(msgid)
        return -1 if interval is None else round(interval * 1e6)

    def due(self, now: float) -> list[str]:
        """Names of the messages to send at ``now``, in message-id order."""
        out: list[str] = []
        if self._active is None:
            self._active = [(i, v, str(message_name(i))) for i, v in sorted(self._interval.items()) if v is not None]
        for msgid, interval, name in self._active:
            due = self._due.get(msgid, now)
            if now + 1e-9 >= due:
                out.append(name)
                due += interval
                self._due[msgid] = due if due > now else now + interval
        return out
