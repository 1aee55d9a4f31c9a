"""Bytes from hex text: pasted dumps, ``xxd``/``hexdump -C``/``od -tx1`` output, logic-analyser CSV exports."""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from typing import TextIO

_SPLIT = re.compile(r"[\s,;\"']+")
_HEX = re.compile(r"[0-9A-Fa-f]+")
_COLON_ADDRESS = re.compile(r"^\s*[0-9A-Fa-f]{4,}:\s*(.*)$")  # xxd, "offset: bytes"
_BARE_ADDRESS = re.compile(r"^\s*[0-9A-Fa-f]{6,}\s+(?=[0-9A-Fa-f]{2}(\s|$))(.*)$")  # hexdump -C, od -tx1


MAX_LINE = 1 << 16
"""Characters in one line of hex text at most (a dump line is under 100; a line of any length is not read whole)."""


class SqueezedDumpError(ValueError):
    """The dump tool replaced repeated lines by ``*``: the bytes cannot be recovered from the text."""


class HexLineTooLong(ValueError):
    """A line of hex text longer than :data:`MAX_LINE`: not a dump."""


def capped_lines(text: TextIO, limit: int = MAX_LINE) -> Iterator[str]:
    """The lines of ``text``, each read ``limit`` characters at most; a longer line raises :class:`HexLineTooLong`."""
    number = 0
    while line := text.readline(limit + 1):
        number += 1
        if len(line) > limit and not (len(line) == limit + 1 and line.endswith("\n")):
            raise HexLineTooLong(f"hex text line {number} is longer than {limit} characters: not a hex dump "
                                 "(split it into lines, or pass the bytes without --hex)")
        yield line


class HexText:
    """Turns hex text into bytes line by line; remembers whether the text carries an address column."""

    def __init__(self) -> None:
        self.addressed = False

    def line_bytes(self, line: str) -> bytes:
        """The bytes one text line holds.

        Address columns and ASCII columns of dump tools are dropped. If a line has ``0x``-prefixed tokens (a
        logic-analyser CSV: time, value, flags), only those count, so times and indices are never read as
        data; otherwise every even-length hex token does. Other tokens (headers, times) are ignored.
        """
        if line.strip() == "*":
            raise SqueezedDumpError("the dump squeezed repeated lines into '*': make it with hexdump -v / od -v")
        line = self._strip_dump_columns(line.split("|", 1)[0])  # hexdump -C: ASCII column between bars
        tokens = [t for t in _SPLIT.split(line.strip()) if t]
        prefixed = [t[2:] for t in tokens if t[:2] in ("0x", "0X")]
        candidates = prefixed if prefixed else [t for t in tokens if len(t) % 2 == 0]
        out = bytearray()
        for token in candidates:
            if _HEX.fullmatch(token):
                out += bytes.fromhex(token if len(token) % 2 == 0 else "0" + token)
        return bytes(out)

    def _strip_dump_columns(self, line: str) -> str:
        match = _COLON_ADDRESS.match(line)
        if match:
            self.addressed = True
            return match.group(1).split("  ", 1)[0]  # xxd: two spaces before the ASCII column
        match = _BARE_ADDRESS.match(line)
        if match:
            self.addressed = True
            return match.group(2)
        if self.addressed and _HEX.fullmatch(line.strip()):
            return ""  # the address-only last line of hexdump / od
        return line


def hex_chunks(lines: Iterable[str], chunk: int = 1 << 16) -> Iterator[bytes]:
    """Stream the bytes of hex text in chunks of about ``chunk`` bytes."""
    reader = HexText()
    pending = bytearray()
    for line in lines:
        pending += reader.line_bytes(line)
        if len(pending) >= chunk:
            yield bytes(pending)
            pending.clear()
    if pending:
        yield bytes(pending)
