"""JSON lines from outside the process (operator commands, the HIL fault port), parsed at a bounded cost.

``json.loads`` recurses once per nesting level, so ``[[[[...`` a few thousand deep raises RecursionError, and a
number of 5000 digits raises a plain ValueError; both would escape a parser that only expects JSONDecodeError.
Here the depth is measured first without recursion (strings removed, then a running sum of the brackets), and
every refusal is one :class:`JsonLineError`.
"""

from __future__ import annotations

import json
import re
from itertools import accumulate
from typing import Any

MAX_DEPTH = 32
"""Nesting levels of arrays and objects in one line (a command needs 3)."""

_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")
_STEP = {"[": 1, "{": 1, "]": -1, "}": -1}


class JsonLineError(ValueError):
    """The line is not JSON, or nests deeper than the limit."""


def nesting_depth_exceeds(text: str, max_depth: int) -> bool:
    brackets = _NOT_BRACKET.sub("", _STRING.sub("", text))
    return max(accumulate(map(_STEP.__getitem__, brackets)), default=0) > max_depth


def loads_line(line: bytes | str, max_depth: int = MAX_DEPTH) -> Any:
    """``json.loads`` of one line, refusing more than ``max_depth`` levels; raises only :class:`JsonLineError`."""
    try:
        text = line.decode("utf-8") if isinstance(line, bytes | bytearray) else line
    except UnicodeDecodeError as exc:
        raise JsonLineError(f"not JSON: {exc}") from None
    if nesting_depth_exceeds(text, max_depth):
        raise JsonLineError(f"not JSON: nested deeper than {max_depth} levels")
    try:
        return json.loads(text)
    except ValueError as exc:  # JSONDecodeError, and numbers past the int digit limit
        raise JsonLineError(f"not JSON: {exc}") from None
