"""Validated configuration: pydantic v2 models loaded from YAML. :func:`load_config` is the one entry point.

Loading runs, in order: safe YAML (with ``extends:``), the pydantic models (types, ranges, enums), the cross-field
rules (:mod:`aet_rt.config.checks`) and the bus/CPU budget (:mod:`aet_rt.config.budget`). Every refusal is a
:class:`ConfigError` whose issues name the field path, the reason and the file line.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from pydantic import ValidationError

from aet_rt.config.errors import ConfigError, ConfigIssue
from aet_rt.config.model import AetConfig
from aet_rt.config.yamlsrc import PathKey, SourceMap, load_yaml_tree

__all__ = ["AetConfig", "ConfigError", "ConfigIssue", "load_config", "load_config_tree", "validate_tree"]


def _format_loc(loc: tuple[str | int, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def parse_path(path: str) -> PathKey:
    """Inverse of the issue path format: ``devices.imus[2].baud`` → ``('devices', 'imus', 2, 'baud')``."""
    parts: list[str | int] = []
    for name, index in re.findall(r"([^.\[\]]+)|\[(\d+)\]", path):
        parts.append(int(index) if index else name)
    return tuple(parts)


def _locate(issue: ConfigIssue, sources: SourceMap) -> ConfigIssue:
    if issue.file is not None:
        return issue
    file, line = sources.locate(parse_path(issue.path))
    return ConfigIssue(issue.path, issue.message, file, line)


def validate_tree(data: dict[str, object], sources: SourceMap | None = None) -> AetConfig:
    """Validate an already-loaded mapping; raise :class:`ConfigError` naming every bad field."""
    sources = sources or SourceMap()
    try:
        return AetConfig.model_validate(data)
    except ValidationError as exc:
        issues = []
        for err in exc.errors(include_url=False):
            loc = tuple(p for p in err["loc"] if isinstance(p, str | int))
            file, line = sources.locate(loc)
            message = "unknown key (not allowed here)" if err["type"] == "extra_forbidden" else err["msg"]
            message = message.removeprefix("Value error, ")
            issues.append(ConfigIssue(_format_loc(loc), message, file, line))
        raise ConfigError(issues) from None
    except ConfigError as exc:
        raise ConfigError([_locate(i, sources) for i in exc.issues]) from None


def load_config_tree(path: str | Path, extends_roots: Sequence[Path] = ()) -> tuple[dict[str, object], SourceMap]:
    """The merged YAML mapping and its source lines, before validation (for tools that report on the raw file)."""
    return load_yaml_tree(Path(path), extends_roots)


def load_config(path: str | Path, extends_roots: Sequence[Path] = ()) -> AetConfig:
    """Load and validate a YAML configuration file (safe loading only, bounded cost).

    ``extends:`` may name files in the config's own directory tree, the shipped ``configs/`` and
    ``extends_roots``."""
    data, sources = load_yaml_tree(Path(path), extends_roots)
    return validate_tree(data, sources)
