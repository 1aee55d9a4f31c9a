"""Where the authors' logs are (data/authors beside the design notes); tests using them skip if absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parents[2]
_CANDIDATES = [
    Path(os.environ.get("AET_AUTHORS_DATA", "/nonexistent")),
    _ROOT / "data" / "authors",
    _ROOT.parent / "shared" / "data" / "authors",
    _ROOT.parent.parent / "shared" / "data" / "authors",
    Path("/work/shared/data/authors"),
]


def authors_file(prefix: str) -> Path:
    """The log whose name starts with ``prefix`` (e.g. ``"7-"``), or skip the test."""
    for d in _CANDIDATES:
        if d.is_dir():
            hits = sorted(d.glob(f"{prefix}*.csv"))
            if hits:
                return hits[0]
    pytest.skip(f"authors' log {prefix}* not available")
