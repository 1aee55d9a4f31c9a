"""Cost of one operator line on the event loop: parse + validate (``parse_command``) by line length, for the
worst kinds of line that fit (a waypoint list, a long number array, a long string), beside the 1 ms master tick.

This is what ``operator.max_line_bytes`` bounds: a line is handled between ticks, so its cost is how late a tick
can start behind it. Prints one JSON object.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable

from aet_rt.control.commands import OperatorCommandError, parse_command

SIZES = (1024, 4096, 16384, 65536)
REPEATS = 30
_POINT = {"position_m": [1.25, -2.5, 3.75], "duration_s": 1.5, "yaw_deg": 10.0}


def _waypoints(size: int) -> bytes:
    n = max(1, (size - 40) // (len(json.dumps(_POINT)) + 2))
    return json.dumps({"cmd": "waypoints", "points": [_POINT] * min(n, 1000)}).encode()[:size]


def _numbers(size: int) -> bytes:
    return b'{"cmd":"status","x":[' + b"1," * ((size - 30) // 2) + b"1]}"


def _string(size: int) -> bytes:
    return b'{"cmd":"status","x":"' + b"a" * (size - 30) + b'"}'


def _best_ms(line: bytes) -> float:
    best = float("inf")
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        with contextlib.suppress(OperatorCommandError):
            parse_command(line)
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def main() -> None:
    kinds: dict[str, Callable[[int], bytes]] = {"waypoints": _waypoints, "numbers": _numbers, "string": _string}
    out: dict[str, object] = {"tick_ms": 1.0, "repeats": REPEATS}
    for name, make in kinds.items():
        out[name] = {str(size): round(_best_ms(make(size)), 4) for size in SIZES}
    worst16 = max(v["16384"] for k, v in out.items() if isinstance(v, dict))  # type: ignore[index]
    out["worst_at_16KiB_ms"] = worst16
    out["goal"] = "the worst line at the default max_line_bytes (16 KiB) costs less than one master tick (1 ms)"
    out["goal_met"] = worst16 < 1.0
    print(json.dumps(out))


if __name__ == "__main__":
    main()
