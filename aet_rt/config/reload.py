"""Hot reload: validate a new file, diff it against the running config, and accept it only if every change may
be made in flight. A refused plan changes nothing; an accepted one is applied by the daemon at a tick boundary
(:meth:`ReloadPlan.apply_to`). :class:`ConfigFileWatcher` polls file signatures when asked (it never reads a clock).
"""

from __future__ import annotations

import enum
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from aet_rt.config import load_config_tree, validate_tree
from aet_rt.config.errors import ConfigError, ConfigIssue
from aet_rt.config.model import AetConfig


class ChangeKind(enum.StrEnum):
    IN_FLIGHT = "in-flight"
    RESTART = "restart"
    INVALID = "invalid"


# First match wins; anything unlisted needs a restart (the safe default for a new field).
_IN_FLIGHT = [
    (r"control\..*", "gain or limit"),
    (r"failsafes\..*", "failsafe threshold"),
    (r"logging\.(level|status_period_s|status)", "logging"),
    (r"devices\.servo_bus\.servos\[\d+\]\.limits\..*", "servo limit"),
    (r"devices\.servo_bus\.(reply_timeout_margin_us|retry\..*)", "reply timeout / retry policy"),
    (r"devices\.imus\[\d+\]\.stale_timeout_s", "staleness timeout"),
    (r"devices\.flight_board\.heartbeat_timeout_s|devices\.odometry\.timeout_s", "link timeout"),
    (r"(devices\.(servo_bus|imus\[\d+\]|flight_board|odometry)\.)?max_utilisation", "budget margin"),
    (r"loops\.(\w+\.budget_us|cpu_utilisation_limit|tick_utilisation_limit)", "execution-time budget"),
    (r"(sim|hil)\.faults(\..*)?", "fault injection (emulator side)"),
]
_RESTART = [
    (r"vehicle(\..*)?", "vehicle geometry / calibration"),
    (r".*\.(link|baud)|hil\.serve\..*", "port, link or baud"),
    (r".*\.(id|system_id|component_id|target_\w+|source_\w+|modbus_address|disk|section|axis)", "device identity"),
    (r".*(rate_hz|_hz|message_intervals\..*|outgoing\..*|phase|priority)", "rate or schedule"),
    (r"devices\.(flight_board|odometry)\.signing\..*", "link signing"),
    (r"estimation\..*", "estimator implementation"),
    (r"recording\..*", "flight recorder (its file is opened at start)"),
]


def classify(path: str) -> tuple[ChangeKind, str]:
    for pattern, why in _IN_FLIGHT:
        if re.fullmatch(pattern, path):
            return ChangeKind.IN_FLIGHT, why
    for pattern, why in _RESTART:
        if re.fullmatch(pattern, path):
            return ChangeKind.RESTART, why
    return ChangeKind.RESTART, "structure of the runtime"


@dataclass(frozen=True, slots=True)
class Change:
    path: str
    old: Any
    new: Any
    kind: ChangeKind
    reason: str

    def __str__(self) -> str:
        return f"{self.kind.value:9} {self.path}: {self.old!r} -> {self.new!r} ({self.reason})"


_MISSING = object()


def diff(old: Any, new: Any, path: str = "") -> Iterator[tuple[str, Any, Any]]:
    """(path, old, new) for every differing leaf; lists of one length compare item by item."""
    if isinstance(old, dict) and isinstance(new, dict):
        for k in {**old, **new}:
            sub = f"{path}.{k}" if path else str(k)
            yield from diff(old.get(k, _MISSING), new.get(k, _MISSING), sub)
    elif isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            yield from diff(a, b, f"{path}[{i}]")
    elif old != new:
        yield path, (None if old is _MISSING else old), (None if new is _MISSING else new)


class ReloadRefused(ConfigError):
    """:meth:`ReloadPlan.apply_to` on a refused or stale plan."""


@dataclass
class ConfigHolder:
    """The running configuration the daemon's tasks read; replaced whole, only at a tick boundary."""

    current: AetConfig
    generation: int = 0

    def replace(self, expected: AetConfig, new: AetConfig) -> None:
        if self.current is not expected:
            raise ReloadRefused([ConfigIssue("", "the running config changed since the plan was made; plan again")])
        self.current = new
        self.generation += 1


@dataclass(frozen=True)
class ReloadPlan:
    source: str
    running: AetConfig
    changes: tuple[Change, ...]
    new: AetConfig | None
    issues: tuple[ConfigIssue, ...] = field(default=())

    @property
    def accepted(self) -> bool:
        return self.new is not None and all(c.kind is ChangeKind.IN_FLIGHT for c in self.changes)

    def explain(self) -> str:
        if self.accepted:
            head = f"reload of {self.source}: accepted, {len(self.changes)} change(s) applied at the next tick"
            if not self.changes:
                head = f"reload of {self.source}: no changes"
        else:
            n_restart = sum(c.kind is ChangeKind.RESTART for c in self.changes)
            why = [f"{len(self.issues)} invalid value(s)"] if self.issues else []
            why += [f"{n_restart} change(s) need a restart"] if n_restart else []
            head = f"reload of {self.source}: REFUSED ({', '.join(why)}); the running config stays in force"
        lines = [head, *(f"  {c}" for c in self.changes)]
        lines += [f"  invalid   {i}" for i in self.issues if not any(c.path == i.path for c in self.changes)]
        return "\n".join(lines)

    def apply_to(self, holder: ConfigHolder) -> AetConfig:
        """Install the new config in ``holder`` (call at a tick boundary); raise :class:`ReloadRefused` if refused."""
        if not self.accepted or self.new is None:
            raise ReloadRefused([ConfigIssue("", self.explain())])
        holder.replace(self.running, self.new)
        return self.new


def plan_reload(running: AetConfig, path: str | Path, extends_roots: Sequence[Path] = ()) -> ReloadPlan:
    """Validate ``path`` and classify every difference from ``running``; never raises for a bad file."""
    old_tree = running.model_dump(mode="json")
    try:
        data, sources = load_config_tree(path, extends_roots)
        new = validate_tree(data, sources)
    except ConfigError as exc:
        return _invalid_plan(running, str(path), old_tree, exc.issues, extends_roots)
    changes = tuple(Change(p, a, b, *classify(p)) for p, a, b in diff(old_tree, new.model_dump(mode="json")))
    return ReloadPlan(str(path), running, changes, new)


def _overlay(old: Any, raw: Any) -> Any:
    """The raw YAML laid over the running values, so that defaults the file leaves out do not show as changes."""
    if isinstance(old, dict) and isinstance(raw, dict):
        return {**old, **{k: _overlay(old.get(k), v) for k, v in raw.items()}}
    if isinstance(old, list) and isinstance(raw, list) and len(old) == len(raw):
        return [_overlay(o, r) for o, r in zip(old, raw, strict=True)]
    return raw


def _invalid_plan(running: AetConfig, source: str, old_tree: Any, issues: list[ConfigIssue],
                  extends_roots: Sequence[Path]) -> ReloadPlan:
    try:
        raw, _ = load_config_tree(source, extends_roots)
    except ConfigError:
        raw = {}
    bad = {i.path: (f"{i.file}:{i.line}: " if i.line is not None else "") + i.message for i in issues}
    changes = []
    for leaf, old, new in diff(old_tree, _overlay(old_tree, raw)):
        if leaf in bad:
            changes.append(Change(leaf, old, new, ChangeKind.INVALID, bad[leaf]))
        else:
            changes.append(Change(leaf, old, new, *classify(leaf)))
    return ReloadPlan(source, running, tuple(changes), None, tuple(issues))


Signature = tuple[tuple[int, int, int] | None, ...]


class StatResult(Protocol):
    @property
    def st_mtime_ns(self) -> int: ...
    @property
    def st_size(self) -> int: ...
    @property
    def st_ino(self) -> int: ...


def _files_of(path: Path) -> tuple[Path, ...]:
    """The file and every file its ``extends:`` chain pulls in."""
    try:
        _, sources = load_config_tree(path)
    except ConfigError:
        return (path,)
    files = {Path(f) for f, _ in sources.lines.values()}
    return (path.resolve(), *sorted(files - {path.resolve()}))


class ConfigFileWatcher:
    """Reports whether the config file (or a file it extends) changed since the last poll."""

    def __init__(self, path: str | Path, stat: Callable[[Path], StatResult] = os.stat) -> None:
        self.path = Path(path)
        self._stat = stat
        self._files = _files_of(self.path)
        self._last = self._signature()

    def _signature(self) -> Signature:
        out: list[tuple[int, int, int] | None] = []
        for f in self._files:
            try:
                st = self._stat(f)
            except OSError:
                out.append(None)
            else:
                out.append((st.st_mtime_ns, st.st_size, st.st_ino))
        return tuple(out)

    def poll(self) -> bool:
        sig = self._signature()
        changed = sig != self._last
        if changed:
            self._files = _files_of(self.path)  # the extends chain may itself have changed
            sig = self._signature()
        self._last = sig
        return changed
