"""The stale-compiled-tree guard (aet_rt.compiled) on a fake tree: empty files stand in for the .so products."""

from __future__ import annotations

import os
from importlib.machinery import EXTENSION_SUFFIXES
from pathlib import Path

from aet_rt.compiled import GROUP, compiled_files, refuse_stale, stale_reasons, write_manifest

SUFFIX = EXTENSION_SUFFIXES[0]


def _tree(root: Path) -> tuple[Path, Path]:
    src = root / "protocols" / "codec.py"
    src.parent.mkdir(parents=True)
    src.write_text("X = 1\n")
    (root / "aet_rt").mkdir()
    write_manifest(root, ["protocols/codec.py"])
    ext = src.with_name("codec" + SUFFIX)
    ext.write_bytes(b"")
    (root / f"{GROUP}__mypyc{SUFFIX}").write_bytes(b"")
    os.utime(src, (1_000, 1_000))
    os.utime(ext, (2_000, 2_000))  # compiled after the source was last written
    return src, ext


def test_pure_tree_is_never_stale(tmp_path: Path) -> None:
    (tmp_path / "protocols").mkdir()
    (tmp_path / "protocols" / "codec.py").write_text("X = 1\n")
    (tmp_path / "aet_rt").mkdir()
    assert stale_reasons(tmp_path) == []
    assert refuse_stale(tmp_path) is None
    assert compiled_files(tmp_path) == []


def test_fresh_build_passes(tmp_path: Path) -> None:
    _tree(tmp_path)
    assert stale_reasons(tmp_path) == []
    assert len(compiled_files(tmp_path)) == 2


def test_source_newer_than_its_extension_is_stale(tmp_path: Path) -> None:
    src, _ = _tree(tmp_path)
    os.utime(src, (3_000, 3_000))
    assert stale_reasons(tmp_path) == ["protocols/codec.py was modified after it was compiled"]
    refusal = refuse_stale(tmp_path)
    assert refusal is not None and "mypyc_build.py build" in refusal


def test_edit_that_kept_an_old_mtime_is_caught_by_the_hash(tmp_path: Path) -> None:
    src, _ = _tree(tmp_path)
    src.write_text("X = 2\n")
    os.utime(src, (1_000, 1_000))
    assert stale_reasons(tmp_path) == ["protocols/codec.py differs from the source that was compiled"]


def test_missing_manifest_source_or_shared_library(tmp_path: Path) -> None:
    src, ext = _tree(tmp_path)
    (tmp_path / f"{GROUP}__mypyc{SUFFIX}").unlink()
    assert stale_reasons(tmp_path) == [f"the shared library {GROUP}__mypyc.*.so is missing"]
    src.unlink()
    assert f"{ext.relative_to(tmp_path)}: its source protocols/codec.py is gone" in stale_reasons(tmp_path)
    (tmp_path / f".{GROUP}-manifest.json").unlink()
    assert "no readable build manifest" in stale_reasons(tmp_path)[0]
