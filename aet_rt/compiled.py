"""Detect a stale compiled tree (tools/mypyc_build.py, experimental) before anything runs from it.

Python imports ``x.cpython-311-*.so`` in preference to ``x.py`` in the same directory, so after editing a
compiled module's source the old machine code keeps running, silently — in every process using this checkout,
including the editable install in a shared venv. A compiled module counts as stale when its source is newer
than its ``.so``, when the source's sha256 differs from the one recorded just before it was compiled (an edit
made during the build, or a checkout that kept the old mtime), or when the source is gone. Only the file
system is read: nothing is imported. This module itself is never compiled.
"""

from __future__ import annotations

import hashlib
import json
from importlib.machinery import EXTENSION_SUFFIXES
from pathlib import Path

GROUP = "aet_mypyc"
"""mypyc group name: the shared library is ``<root>/aet_mypyc__mypyc.<suffix>``."""
PACKAGES = ("protocols", "aet_rt")
ROOT = Path(__file__).resolve().parents[1]


def _manifest_path(root: Path) -> Path:
    return root / f".{GROUP}-manifest.json"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _source_of(ext: Path) -> Path | None:
    for suffix in EXTENSION_SUFFIXES:
        if ext.name.endswith(suffix):
            return ext.with_name(ext.name[: -len(suffix)] + ".py")
    return None


def compiled_files(root: Path = ROOT) -> list[Path]:
    """Every build product the compiled tree put in the source tree (any interpreter's suffix)."""
    found = sorted(p for pkg in PACKAGES for p in (root / pkg).rglob("*.so") if p.is_file())
    found += sorted(root.glob(f"{GROUP}__mypyc*.so"))
    return found


def write_manifest(root: Path, sources: list[str]) -> None:
    """Record the sha256 of each source about to be compiled (called by the build, before compiling)."""
    data = {src: _sha256(root / src) for src in sources}
    _manifest_path(root).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def stale_reasons(root: Path = ROOT) -> list[str]:
    """Why the compiled tree must not be used; empty when there is none or it matches its sources."""
    exts = [p for pkg in PACKAGES for p in (root / pkg).rglob("*.so") if _source_of(p) is not None]
    if not exts:
        return []
    try:
        manifest: dict[str, str] = json.loads(_manifest_path(root).read_text())
    except (OSError, ValueError):
        return [f"{len(exts)} compiled modules but no readable build manifest {_manifest_path(root).name}"]
    reasons = []
    for ext in exts:
        src = _source_of(ext)
        assert src is not None
        rel = str(src.relative_to(root))
        if not src.exists():
            reasons.append(f"{ext.relative_to(root)}: its source {rel} is gone")
        elif src.stat().st_mtime > ext.stat().st_mtime:
            reasons.append(f"{rel} was modified after it was compiled")
        elif manifest.get(rel) != _sha256(src):
            reasons.append(f"{rel} differs from the source that was compiled")
    if not list(root.glob(f"{GROUP}__mypyc*.so")):
        reasons.append(f"the shared library {GROUP}__mypyc.*.so is missing")
    return reasons


def refuse_stale(root: Path = ROOT) -> str | None:
    """A one-paragraph refusal for a stale compiled tree, or None when it is fine (or absent)."""
    reasons = stale_reasons(root)
    if not reasons:
        return None
    shown = "\n  ".join(reasons[:10]) + ("\n  ..." if len(reasons) > 10 else "")
    return (f"stale compiled modules (mypyc) in {root}:\n  {shown}\n"
            "rebuild with `python tools/mypyc_build.py build` or return to pure Python with `... clean`")
