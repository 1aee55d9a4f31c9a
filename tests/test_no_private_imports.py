"""No module of the package, protocols/ or tools/ imports another module's private name or a private module.

A leading underscore says "used only here"; a name that another module needs is part of its module's interface and
is named as such. Relative imports count too: ``from ._checks import x`` imports a private module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ("aet_rt", "protocols", "tools")


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_imports(path: Path) -> list[str]:
    """``line: import`` for each import in ``path`` of a private name or through a private module."""
    found: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.ImportFrom):
            module = "." * node.level + (node.module or "")
            names = [a.name for a in node.names]
            if any(_private(part) for part in module.lstrip(".").split(".") if part) or any(map(_private, names)):
                found.append(f"{node.lineno}: from {module} import {', '.join(names)}")
        elif isinstance(node, ast.Import):
            found.extend(f"{node.lineno}: import {a.name}" for a in node.names
                         if any(_private(part) for part in a.name.split(".")))  # fmt: skip
    return found


def _sources() -> list[Path]:
    return sorted(p for d in CHECKED for p in (ROOT / d).rglob("*.py"))


def test_the_checked_trees_have_sources() -> None:
    assert len(_sources()) > 100


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_name_is_imported_across_modules(path: Path) -> None:
    assert private_imports(path) == []


def test_the_check_sees_each_form(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text(
        "from a.b import _x\nfrom ._checks import y\nimport a._mod\nfrom a import b as _b\n"
        "from __future__ import annotations\nfrom a import __version__\nimport a.b\n"
    )
    assert private_imports(src) == ["1: from a.b import _x", "2: from ._checks import y", "3: import a._mod"]
