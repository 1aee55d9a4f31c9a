"""Safe YAML loading that remembers where every value came from (file and line), with ``extends:`` merging."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from aet_rt.config.errors import ConfigError, ConfigIssue

PathKey = tuple[str | int, ...]


@dataclass
class SourceMap:
    """Where each value path was defined: path → (file, 1-based line)."""

    lines: dict[PathKey, tuple[str, int]] = field(default_factory=dict)

    def locate(self, path: PathKey) -> tuple[str | None, int | None]:
        # Walk up to the nearest ancestor with a known position (a missing field is reported at its parent).
        for n in range(len(path), -1, -1):
            hit = self.lines.get(path[:n])
            if hit is not None:
                return hit
        return None, None


def _record(node: yaml.Node, path: PathKey, file: str, out: dict[PathKey, tuple[str, int]]) -> None:
    out[path] = (file, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            if isinstance(key_node, yaml.ScalarNode):
                _record(value_node, (*path, str(key_node.value)), file, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _record(item, (*path, i), file, out)


def _load_one(path: Path) -> tuple[Any, dict[PathKey, tuple[str, int]]]:
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([ConfigIssue("", f"cannot read: {exc.strerror or exc}", file)]) from exc
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([ConfigIssue("", f"YAML syntax: {problem}", file, line)]) from exc
    lines: dict[PathKey, tuple[str, int]] = {(): (file, 1)}  # an empty file: missing fields still name it
    if node is not None:
        _record(node, (), file, lines)
    return data, lines


def _merge(base: Any, over: Any) -> Any:
    if isinstance(base, dict) and isinstance(over, dict):
        merged = dict(base)
        for k, v in over.items():
            merged[k] = _merge(base[k], v) if k in base else v
        return merged
    return over


def load_yaml_tree(path: Path, _seen: tuple[Path, ...] = ()) -> tuple[dict[str, Any], SourceMap]:
    """Load ``path`` (and, recursively, the file its ``extends:`` names, relative to it) into one mapping."""
    path = path.resolve()
    if path in _seen:
        chain = " -> ".join(str(p) for p in (*_seen, path))
        raise ConfigError([ConfigIssue("extends", f"circular extends: {chain}", str(path))])
    data, lines = _load_one(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError([ConfigIssue("", "top level must be a mapping", str(path), 1)])
    parent = data.pop("extends", None)
    if parent is None:
        return data, SourceMap(lines)
    if not isinstance(parent, str):
        file, line = lines.get(("extends",), (str(path), 1))
        raise ConfigError([ConfigIssue("extends", "must be a file name (string)", file, line)])
    target = path.parent / parent
    if not target.is_file():
        file, line = lines.get(("extends",), (str(path), 1))
        why = "is a directory" if target.is_dir() else "no such file"
        raise ConfigError(
            [ConfigIssue("extends", f"{parent!r} ({target}): {why}; it is relative to this file", file, line)]
        )
    base, base_map = load_yaml_tree(target, (*_seen, path))
    merged_lines = dict(base_map.lines)
    merged_lines.update({k: v for k, v in lines.items() if k != ("extends",)})
    return _merge(base, data), SourceMap(merged_lines)
