"""Each public class name of aet_rt/ and protocols/ is defined in one module, so no import needs an alias."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aet_rt", "protocols")


def _top_level_classes(tree: ast.Module) -> list[str]:
    found = []
    for node in tree.body:
        body = node.body if isinstance(node, ast.If) else [node]  # classes under `if TYPE_CHECKING:` count too
        found += [n.name for n in body if isinstance(n, ast.ClassDef)]
    return found


def public_class_modules() -> dict[str, list[str]]:
    """Every public top-level class name in the packages, with the modules that define it."""
    where: dict[str, list[str]] = defaultdict(list)
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            for name in _top_level_classes(ast.parse(path.read_text(encoding="utf-8"))):
                if not name.startswith("_"):
                    where[name].append(path.relative_to(ROOT).as_posix())
    return where


def test_no_public_class_name_is_defined_twice() -> None:
    twice = {name: paths for name, paths in public_class_modules().items() if len(paths) > 1}
    assert twice == {}


def test_the_check_sees_a_class_under_an_if() -> None:
    tree = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    class A: ...\nclass B: ...\n")
    assert _top_level_classes(tree) == ["A", "B"]
