"""Safe YAML loading that remembers where every value came from (file and line), with ``extends:`` merging.

A config file is input like any other, so its cost is bounded before anything walks it: the file's size, the
nesting depth, the number of aliases, and the size the document would have if every alias were a copy (computed
on the node graph, where an alias is one shared node, so a "billion laughs" file is refused without expanding
it). A recursive alias, bytes that are not UTF-8 and an ``extends:`` outside the allowed directories are refused
as :class:`ConfigError`, like any other bad file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from aet_rt.config.errors import ConfigError, ConfigIssue

PathKey = tuple[str | int, ...]

MAX_FILE_BYTES = 1 << 20
"""The largest config file read (the shipped ones are a few KiB)."""
MAX_DEPTH = 64
"""The deepest nesting of mappings and sequences, aliases followed."""
MAX_ALIASES = 1000
"""Aliases (``*name``) in one file."""
MAX_NODES = 100_000
"""Values in one file counted as if every alias were a copy (what validation and the line map will walk)."""
MAX_EXTENDS = 16
"""Files in one ``extends:`` chain."""

SHIPPED_CONFIGS = Path(__file__).resolve().parents[2] / "configs"
"""The repository's ``configs/``: any config may extend the files shipped there."""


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


class _Refused(Exception):
    """A limit hit while composing; carries the line it was hit on."""

    def __init__(self, message: str, line: int | None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with the nesting depth and the alias count bounded while composing (the composer
    recurses once per level, so an unbounded ``[[[[...`` would end in RecursionError)."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise _Refused(f"more than {MAX_ALIASES} aliases", _line(event.start_mark))
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _Refused(f"nested deeper than {MAX_DEPTH} levels", _line(event.start_mark))
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _line(mark: Any) -> int | None:
    return None if mark is None else int(mark.line) + 1


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_shape(root: yaml.Node) -> None:
    """Refuse a recursive alias, or a document too large or too deep once aliases are followed.

    Each node is visited once (memoised by identity), so the work is linear in the file, however the aliases
    multiply what they point at."""
    done: dict[int, tuple[int, int]] = {}  # node id -> (values if aliases were copies, depth)
    open_: set[int] = set()

    def visit(node: yaml.Node) -> tuple[int, int]:
        key = id(node)
        if key in done:
            return done[key]
        if key in open_:
            raise _Refused("recursive alias (a value that contains itself)", node.start_mark.line + 1)
        open_.add(key)
        size, depth = 1, 0
        for child in _children(node):
            child_size, child_depth = visit(child)
            size, depth = size + child_size, max(depth, child_depth)
            if size > MAX_NODES:
                raise _Refused(f"more than {MAX_NODES} values once aliases are expanded", node.start_mark.line + 1)
        if depth + 1 > MAX_DEPTH:
            raise _Refused(f"nested deeper than {MAX_DEPTH} levels once aliases are followed",
                           node.start_mark.line + 1)
        open_.discard(key)
        done[key] = (size, depth + 1)
        return done[key]

    visit(root)


def _record(node: yaml.Node, path: PathKey, file: str, out: dict[PathKey, tuple[str, int]]) -> None:
    out[path] = (file, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            if isinstance(key_node, yaml.ScalarNode):
                _record(value_node, (*path, str(key_node.value)), file, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _record(item, (*path, i), file, out)


def _read_bytes(path: Path) -> bytes:
    try:
        with path.open("rb") as f:
            return f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError([ConfigIssue("", f"cannot read: {exc.strerror or exc}", str(path))]) from exc


def _decode(raw: bytes, file: str) -> str:
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError([ConfigIssue("", f"larger than {MAX_FILE_BYTES} bytes: not a config file", file)])
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        why = f"not UTF-8 text: byte {raw[exc.start]:#04x} at offset {exc.start} ({exc.reason})"
        raise ConfigError([ConfigIssue("", why, file, line)]) from None


def _compose(text: str, file: str) -> tuple[Any, yaml.Node | None]:
    loader = None
    try:
        loader = _BoundedLoader(text)  # the reader checks every character here: it may refuse already
        node = loader.get_single_node()
        if node is None:
            return None, None
        _check_shape(node)
        return _construct(loader, node, file), node
    except _Refused as exc:
        raise ConfigError([ConfigIssue("", f"YAML refused: {exc.message}", file, exc.line)]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        if isinstance(exc, yaml.reader.ReaderError):  # a character YAML does not allow
            line = text.count("\n", 0, exc.position) + 1
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([ConfigIssue("", f"YAML syntax: {problem}", file, line)]) from None
    finally:
        if loader is not None:
            loader.dispose()


def _construct(loader: _BoundedLoader, node: yaml.Node, file: str) -> Any:
    try:
        return loader.construct_document(node)
    except yaml.YAMLError:
        raise
    # A scalar its tag cannot hold: an int of 5000 digits, !!timestamp 2001-02-30 (ValueError), or !!timestamp on
    # a non-date (PyYAML's constructor then fails with AttributeError on its own regex match).
    except (ValueError, OverflowError, TypeError, AttributeError) as exc:
        raise ConfigError([ConfigIssue("", f"YAML value: {exc}", file)]) from None


def parse_yaml_bytes(raw: bytes, file: str) -> tuple[Any, dict[PathKey, tuple[str, int]]]:
    """One file's bytes → (data, line of every value path), within the limits; raises only :class:`ConfigError`."""
    data, node = _compose(_decode(raw, file), file)
    lines: dict[PathKey, tuple[str, int]] = {(): (file, 1)}  # an empty file: missing fields still name it
    if node is not None:
        _record(node, (), file, lines)
    return data, lines


def _load_one(path: Path) -> tuple[Any, dict[PathKey, tuple[str, int]]]:
    return parse_yaml_bytes(_read_bytes(path), str(path))


def _merge(base: Any, over: Any) -> Any:
    if isinstance(base, dict) and isinstance(over, dict):
        merged = dict(base)
        for k, v in over.items():
            merged[k] = _merge(base[k], v) if k in base else v
        return merged
    return over


def extends_roots(path: Path, extra: Sequence[Path] = ()) -> tuple[Path, ...]:
    """Where files named by ``extends:`` may live: the top-level config's directory tree, the shipped configs
    and the directories given explicitly (``aet-run --extends-root``)."""
    roots = [path.resolve().parent, *(Path(p).resolve() for p in extra)]
    if SHIPPED_CONFIGS.is_dir():
        roots.append(SHIPPED_CONFIGS)
    return tuple(roots)


def _parent_of(path: Path, data: dict[str, Any], lines: dict[PathKey, tuple[str, int]],
               roots: tuple[Path, ...]) -> Path | None:
    parent = data.pop("extends", None)
    if parent is None:
        return None
    file, line = lines.get(("extends",), (str(path), 1))
    if not isinstance(parent, str):
        raise ConfigError([ConfigIssue("extends", "must be a file name (string)", file, line)])
    target = path.parent / parent
    try:
        found = target.is_file()
        why = "is a directory" if target.is_dir() else "no such file"
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte
        found, why = False, f"not a usable file name ({exc})"
    if not found:
        raise ConfigError(
            [ConfigIssue("extends", f"{parent!r} ({target}): {why}; it is relative to this file", file, line)]
        )
    resolved = target.resolve()
    if not any(resolved.is_relative_to(root) for root in roots):
        allowed = ", ".join(str(r) for r in roots)
        why = f"{parent!r} ({resolved}) is outside the allowed directories ({allowed}); add --extends-root DIR"
        raise ConfigError([ConfigIssue("extends", why, file, line)])
    return resolved


def load_yaml_tree(path: Path, extra_roots: Sequence[Path] = ()) -> tuple[dict[str, Any], SourceMap]:
    """Load ``path`` (and, recursively, the file its ``extends:`` names, relative to it) into one mapping.

    ``extends:`` may name only files under :func:`extends_roots` (symlinks resolved first)."""
    return _load_chain(path.resolve(), extends_roots(path, extra_roots), ())


def _load_chain(path: Path, roots: tuple[Path, ...], seen: tuple[Path, ...]) -> tuple[dict[str, Any], SourceMap]:
    if path in seen:
        chain = " -> ".join(str(p) for p in (*seen, path))
        raise ConfigError([ConfigIssue("extends", f"circular extends: {chain}", str(path))])
    if len(seen) >= MAX_EXTENDS:
        raise ConfigError([ConfigIssue("extends", f"more than {MAX_EXTENDS} files in the extends chain", str(path))])
    data, lines = _load_one(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError([ConfigIssue("", "top level must be a mapping", str(path), 1)])
    parent = _parent_of(path, data, lines, roots)
    if parent is None:
        return data, SourceMap(lines)
    base, base_map = _load_chain(parent, roots, (*seen, path))
    merged_lines = dict(base_map.lines)
    merged_lines.update({k: v for k, v in lines.items() if k != ("extends",)})
    return _merge(base, data), SourceMap(merged_lines)
