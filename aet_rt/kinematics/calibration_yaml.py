"""Write the ``calibration:`` block of a vehicle YAML, leaving the rest of the file (and its comments) untouched."""

from __future__ import annotations

import contextlib
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any

import yaml

from aet_rt.config.calibration import ArmCalibration
from aet_rt.kinematics.calibration_errors import CalibrationError

_KEY = re.compile(r"^(?P<indent>\s*)calibration:\s*(?P<rest>.*)$")
_VEHICLE = re.compile(r"^vehicle:\s*(?P<rest>.*)$")


def _rounded(v: Any) -> Any:
    if isinstance(v, float):
        return float(f"{v:.10g}")
    if isinstance(v, dict):
        return {k: _rounded(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_rounded(x) for x in v]
    return v


def calibration_block(cal: ArmCalibration, indent: int) -> list[str]:
    """The block as YAML lines (``calibration:`` at ``indent`` spaces), parameters first, fit record last."""
    data = _rounded(cal.model_dump(mode="json", exclude_none=True))
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)
    pad = " " * (indent + 2)
    return [" " * indent + "calibration:"] + [pad + line for line in body.splitlines()]


def _block_end(lines: list[str], start: int, indent: int) -> int:
    end = start + 1
    while end < len(lines):
        line = lines[end]
        stripped = line.strip()
        if stripped and (len(line) - len(line.lstrip())) <= indent:
            break
        end += 1
    while end > start + 1 and not lines[end - 1].strip():
        end -= 1
    return end


def replace_calibration(text: str, cal: ArmCalibration) -> str:
    """``text`` (a vehicle YAML) with its ``vehicle.calibration`` block replaced or added."""
    lines = text.splitlines()
    vehicle = next((i for i, line in enumerate(lines) if _VEHICLE.match(line)), None)
    if vehicle is None:
        raise CalibrationError("no top-level 'vehicle:' mapping in the file")
    if _VEHICLE.match(lines[vehicle]).group("rest").strip():  # type: ignore[union-attr]
        raise CalibrationError("'vehicle:' is written in flow style; write it as a block mapping first")
    vend = _block_end(lines, vehicle, 0)
    child_indent = next(
        (len(s) - len(s.lstrip()) for s in lines[vehicle + 1 : vend] if s.strip() and not s.strip().startswith("#")), 2
    )
    for i in range(vehicle + 1, vend):
        m = _KEY.match(lines[i])
        if m and len(m.group("indent")) == child_indent:
            end = _block_end(lines, i, child_indent)
            new = lines[:i] + calibration_block(cal, child_indent) + lines[end:]
            break
    else:
        new = lines[:vend] + calibration_block(cal, child_indent) + lines[vend:]
    out = "\n".join(new) + "\n"
    check = yaml.safe_load(out)
    ArmCalibration.model_validate(check["vehicle"]["calibration"])
    return out


def write_calibration(path: str | Path, cal: ArmCalibration) -> None:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8") if p.exists() else "vehicle:\n  name: aet\n"
    except OSError as exc:
        raise CalibrationError(f"{p}: cannot read: {exc}") from None
    try:
        write_atomically(p, replace_calibration(text, cal))
    except OSError as exc:
        raise CalibrationError(f"{p}: cannot write: {exc} (the file is unchanged)") from None


def write_atomically(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` all at once: a temporary file beside it, fsynced, renamed over it, the
    directory fsynced. A crash or a full disk leaves the old file or the new one, never a part; the mode of the old
    file is kept, and a symlink at ``path`` is replaced, not written through."""
    mode = stat.S_IMODE(os.lstat(path).st_mode) if path.exists() else 0o644
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
            out.flush()
            os.fchmod(out.fileno(), mode)
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    directory = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        os.fsync(directory)  # the rename itself survives a power loss
    finally:
        os.close(directory)
