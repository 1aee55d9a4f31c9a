"""TIMESYNC: answer the board's requests, estimate the board-minus-companion clock offset from ours.

A request has tc1 = 0 and ts1 = the sender's time (ns); the answer echoes ts1 and puts the answerer's time in
tc1. From an answer to our request, RTT = now − ts1 and offset = tc1 − (ts1 + now) / 2. The estimate is the
sample with the lowest RTT among the last few: its midpoint assumption is the least wrong.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class TimesyncSample:
    offset_ns: int  # board time − our time
    rtt_ns: int


class TimesyncEstimator:
    def __init__(self, window: int = 8, max_rtt_s: float = 0.1) -> None:
        self._samples: deque[TimesyncSample] = deque(maxlen=window)
        self._sent: deque[int] = deque(maxlen=window)
        self._max_rtt_ns = int(max_rtt_s * 1e9)
        self.rejected = 0

    def request(self, now_ns: int) -> tuple[int, int]:
        """(tc1, ts1) of a request sent now."""
        self._sent.append(now_ns)
        return 0, now_ns

    @staticmethod
    def answer(now_ns: int, ts1: int) -> tuple[int, int]:
        """(tc1, ts1) answering a request that carried ``ts1``."""
        return now_ns, ts1

    def on_answer(self, tc1: int, ts1: int, now_ns: int) -> TimesyncSample | None:
        """Take an answer to one of our requests; None if it is not ours or took too long."""
        if ts1 not in self._sent:
            self.rejected += 1
            return None
        rtt = now_ns - ts1
        if rtt < 0 or rtt > self._max_rtt_ns:
            self.rejected += 1
            return None
        sample = TimesyncSample(tc1 - (ts1 + now_ns) // 2, rtt)
        self._samples.append(sample)
        return sample

    @property
    def best(self) -> TimesyncSample | None:
        return min(self._samples, key=lambda s: s.rtt_ns) if self._samples else None

    @property
    def offset_s(self) -> float | None:
        best = self.best
        return None if best is None else best.offset_ns * 1e-9
