"""Validated configuration: pydantic v2 models loaded from YAML. :func:`load_config` is the one entry point."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from aet_rt.config.errors import ConfigError, ConfigIssue
from aet_rt.config.model import AetConfig
from aet_rt.config.yamlsrc import SourceMap, load_yaml_tree

__all__ = ["AetConfig", "ConfigError", "ConfigIssue", "load_config", "validate_tree"]


def _format_loc(loc: tuple[str | int, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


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
            issues.append(ConfigIssue(_format_loc(loc), message, file, line))
        raise ConfigError(issues) from None


def load_config(path: str | Path) -> AetConfig:
    """Load and validate a YAML configuration file (safe loading only)."""
    data, sources = load_yaml_tree(Path(path))
    return validate_tree(data, sources)
