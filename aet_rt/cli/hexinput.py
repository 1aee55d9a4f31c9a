"""Bytes from hex text: pasted dumps and logic-analyser exports (``FD 09 00``, ``0xFD,0x09``, CSV with times)."""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator

_SPLIT = re.compile(r"[\s,;|\"']+")
_HEX = re.compile(r"[0-9A-Fa-f]+")


def _line_bytes(line: str) -> bytes:
    """The bytes one text line holds.

    If a line has ``0x``-prefixed tokens (a logic-analyser CSV: time, value, flags), only those count, so
    timestamps and indices are never read as data; otherwise every even-length hex token does (``fd0900``,
    ``FD 09 00``). Other tokens (headers, times, addresses ending in ``:``) are ignored.
    """
    tokens = [t for t in _SPLIT.split(line.strip()) if t]
    prefixed = [t[2:] for t in tokens if t[:2] in ("0x", "0X")]
    candidates = prefixed if prefixed else [t for t in tokens if len(t) % 2 == 0]
    out = bytearray()
    for token in candidates:
        if _HEX.fullmatch(token):
            out += bytes.fromhex(token if len(token) % 2 == 0 else "0" + token)
    return bytes(out)


def hex_chunks(lines: Iterable[str], chunk: int = 1 << 16) -> Iterator[bytes]:
    """Stream the bytes of hex text in chunks of about ``chunk`` bytes."""
    pending = bytearray()
    for line in lines:
        pending += _line_bytes(line)
        if len(pending) >= chunk:
            yield bytes(pending)
            pending.clear()
    if pending:
        yield bytes(pending)
