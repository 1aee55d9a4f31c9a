"""Hostile config files: every one is refused as a ConfigError at a bounded cost, never a traceback or a blow-up."""

from __future__ import annotations

from pathlib import Path

import pytest

import aet_rt.config.yamlsrc as yamlsrc
from aet_rt.app.main import main
from aet_rt.config import ConfigError, load_config

from .helpers import SIM, write


def _refused(path: Path, **kwargs: object) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(path, **kwargs)  # type: ignore[arg-type]
    return str(info.value)


def laughs(levels: int) -> str:
    """Each level lists the one before ten times: 10**levels values as copies, a few hundred bytes as text."""
    lines = ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


def test_billion_laughs_is_refused_without_expanding_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    walked = 0
    record = yamlsrc._record

    def counting(*args: object) -> None:
        nonlocal walked
        walked += 1
        record(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(yamlsrc, "_record", counting)
    path = write(tmp_path, "laughs.yaml", laughs(9), extends=None)
    assert path.stat().st_size < 1024
    assert "more than 100000 values once aliases are expanded" in _refused(path)
    assert walked == 0  # refused on the node graph, before anything walks the aliases as copies


def test_many_aliases_are_refused(tmp_path: Path) -> None:
    body = "a: &a 1\nb: [" + ", ".join(["*a"] * (yamlsrc.MAX_ALIASES + 1)) + "]\n"
    assert f"more than {yamlsrc.MAX_ALIASES} aliases" in _refused(write(tmp_path, "a.yaml", body, extends=None))


def test_aliases_within_the_limits_still_load(tmp_path: Path) -> None:
    body = """\
        failsafes:
          task_overruns: &overruns {count: 7}
        x_unused: *overruns
    """
    text = _refused(write(tmp_path, "ok.yaml", body))
    assert "x_unused: unknown key" in text  # the alias loaded; only validation speaks


@pytest.mark.parametrize("body", ["a: &a [*a]\n", "a: &a {b: *a}\n"])
def test_recursive_alias_is_a_config_error(tmp_path: Path, body: str) -> None:
    text = _refused(write(tmp_path, "r.yaml", body, extends=None))
    assert "r.yaml:1" in text and "recursive alias" in text


@pytest.mark.parametrize("opener", ["[", "{a: ", "- "])
def test_deep_nesting_is_refused(tmp_path: Path, opener: str) -> None:
    body = opener * 3000 + "\n" if opener != "- " else "".join(" " * (2 * i) + "-\n" for i in range(300))
    assert f"nested deeper than {yamlsrc.MAX_DEPTH} levels" in _refused(write(tmp_path, "d.yaml", body, extends=None))


def test_non_utf8_names_the_byte_offset(tmp_path: Path) -> None:
    path = tmp_path / "bin.yaml"
    path.write_bytes(b"logging:\n  level: \xff\xfeINFO\n")
    text = _refused(path)
    assert "bin.yaml:2" in text and "not UTF-8" in text and "0xff at offset 18" in text


def test_oversize_file_is_refused_before_parsing(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_text("#" * yamlsrc.MAX_FILE_BYTES + "\n", encoding="utf-8")
    assert f"larger than {yamlsrc.MAX_FILE_BYTES} bytes" in _refused(path)


@pytest.mark.parametrize("scalar", ["1" * 5000, "!!timestamp 2001-02-30"])
def test_scalar_its_tag_cannot_hold_is_a_config_error(tmp_path: Path, scalar: str) -> None:
    assert "YAML value" in _refused(write(tmp_path, "v.yaml", f"a: {scalar}\n", extends=None))


def test_extends_outside_the_config_tree_is_refused(tmp_path: Path) -> None:
    outside = write(tmp_path, "outside.yaml", "logging: {level: DEBUG}\n")
    inner = tmp_path / "site"
    inner.mkdir()
    child = write(inner, "c.yaml", "extends: ../outside.yaml\n", extends=None)
    assert "is outside the allowed directories" in _refused(child)
    assert outside.is_file() and load_config(child, extends_roots=[tmp_path]).logging.level == "DEBUG"


def test_extends_through_a_symlink_out_of_the_tree_is_refused(tmp_path: Path) -> None:
    write(tmp_path, "outside.yaml", "logging: {level: DEBUG}\n")
    inner = tmp_path / "site"
    inner.mkdir()
    (inner / "base.yaml").symlink_to(tmp_path / "outside.yaml")
    assert "is outside the allowed directories" in _refused(write(inner, "c.yaml", "extends: base.yaml\n", None))


@pytest.mark.parametrize("target", ["/etc/passwd", "../../../../../../../../etc/hostname"])
def test_extends_to_system_files_is_refused_without_reading_them(tmp_path: Path, target: str) -> None:
    text = _refused(write(tmp_path, "c.yaml", f"extends: {target}\n", extends=None))
    assert "outside the allowed directories" in text or "no such file" in text


def test_shipped_configs_may_be_extended_from_anywhere(tmp_path: Path) -> None:
    assert load_config(write(tmp_path, "c.yaml", "logging: {level: DEBUG}\n", extends=SIM)).logging.level == "DEBUG"


def test_aet_run_extends_root_flag(tmp_path: Path) -> None:
    write(tmp_path, "base.yaml", "logging: {level: DEBUG}\n")
    inner = tmp_path / "site"
    inner.mkdir()
    child = write(inner, "c.yaml", "extends: ../base.yaml\n", extends=None)
    assert main(["--config", str(child), "--check"]) == 1
    assert main(["--config", str(child), "--check", "--extends-root", str(tmp_path)]) == 0


@pytest.mark.parametrize("body", [b"a: 1\nb: \x07\n", b"a: !!timestamp nope\n", b"a: !!int [1]\n"])
def test_what_the_fuzzer_found_is_a_config_error(tmp_path: Path, body: bytes) -> None:
    """A control character (refused by PyYAML's reader before parsing) and a tag on a value it cannot hold."""
    path = tmp_path / "f.yaml"
    path.write_bytes(body)
    text = _refused(path)
    assert "YAML" in text
