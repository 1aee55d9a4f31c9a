"""Writing small config files that extend the shipped ones."""

from __future__ import annotations

import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
SIM = CONFIGS / "sim.yaml"
EXAMPLES = CONFIGS / "examples"


def write(tmp: Path, name: str, body: str, extends: Path | None = SIM) -> Path:
    """Write ``body`` (dedented) to tmp/name, prefixed with ``extends:`` when given."""
    text = textwrap.dedent(body).lstrip("\n")
    if extends is not None:
        text = f"extends: {extends}\n" + text
    path = tmp / name
    path.write_text(text, encoding="utf-8")
    return path


def line_of(path: Path, needle: str) -> int:
    """1-based line of the first line containing ``needle``."""
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if needle in line:
            return n
    raise AssertionError(f"{needle!r} not in {path}")


SERVOS = """
    servos:
      - {id: 1, name: s1_r, section: 1, axis: r}
      - {id: 2, name: s1_p, section: 1, axis: p}
      - {id: 3, name: s2_r, section: 2, axis: r}
      - {id: 4, name: s2_p, section: 2, axis: p}
      - {id: 5, name: s3_r, section: 3, axis: r}
      - {id: 6, name: s3_p, section: 3, axis: p}
"""
