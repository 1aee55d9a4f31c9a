"""The layering rules the whole project relies on."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN_IN_PROTOCOLS = {"aet_rt", "asyncio", "time", "socket", "serial", "threading", "numpy"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_protocols_is_pure() -> None:
    for path in (ROOT / "protocols").rglob("*.py"):
        bad = _imports(path) & FORBIDDEN_IN_PROTOCOLS
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"
