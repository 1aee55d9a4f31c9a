"""A short run of the fuzz driver (tools/fuzz/run.py) over every parser and dissector of protocols/, the YAML
config loader, the operator command parser and the HIL fault port's line handler."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

FUZZ = Path(__file__).resolve().parents[1] / "tools" / "fuzz"
sys.path.insert(0, str(FUZZ))

from run import artifacts_dir, buffered_bytes, fuzz_target  # noqa: E402
from targets import all_targets  # noqa: E402

INPUTS = 3_000
WHOLE_INPUTS = {"config.yaml_loader": 1_500}  # pure-Python YAML and validation: ~0.3 ms an input
BUFFER_LIMIT = 4_096  # every frame of these protocols is < 300 bytes: a parser holding more is leaking

TARGETS = {t.name: t for t in all_targets()}


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_fuzz_short(name: str) -> None:
    # time_bound=0: no wall-clock limit inside the suite; pytest-timeout catches a real hang
    target = TARGETS[name]
    inputs = WHOLE_INPUTS.get(name, INPUTS)
    result = fuzz_target(target, inputs, seed=1, time_bound=0, buffer_limit=BUFFER_LIMIT, reset=1_000)
    assert result["inputs"] == inputs and result["seeds"] > 0
    assert result["exceptions"] == 0, result["failures"]
    assert result["hangs"] == 0, result["failures"]
    assert result["violations"] == 0, result["failures"]
    if target.call:
        assert result["events"] == inputs
    else:
        assert result["events"] > inputs  # the seeds really are frames: the run exercised the decoders


def test_buffer_probe_sees_a_held_partial_frame() -> None:
    parser = TARGETS["mavlink.MavlinkCodec"].make()
    before = buffered_bytes(parser)
    parser.feed(b"\xfd\x20\x00\x00\x01\x01\x01")
    assert buffered_bytes(parser) == before + 7


def test_crash_artifacts_go_to_a_private_directory_never_a_fixed_shared_one(tmp_path: Path) -> None:
    first, second = artifacts_dir(None), artifacts_dir(None)
    try:
        assert first != second and (first.stat().st_mode & 0o777) == 0o700
    finally:
        first.rmdir()
        second.rmdir()
    assert (artifacts_dir(tmp_path / "crashes").stat().st_mode & 0o777) == 0o700
