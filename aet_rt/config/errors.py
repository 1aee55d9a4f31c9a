"""Errors of the configuration layer: every issue names the field path, the reason and, where known, the line."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ConfigIssue:
    """One problem with a configuration: ``path`` like ``vehicle.arm.sections[1].length_m``."""

    path: str
    message: str
    file: str | None = None
    line: int | None = None

    def __str__(self) -> str:
        where = ""
        if self.file is not None:
            where = f"{self.file}:{self.line}: " if self.line is not None else f"{self.file}: "
        return f"{where}{self.path or '<root>'}: {self.message}"


class ConfigError(Exception):
    """A configuration was refused. ``issues`` lists every reason; ``str()`` prints one per line."""

    def __init__(self, issues: list[ConfigIssue]) -> None:
        self.issues = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))
