"""Stored fingerprints of what the determinism tests' seeded runs produce.

Two runs that agree with each other prove only that the code repeats itself: a change of behaviour, or a seed that
no longer reaches its generator, repeats too. So each determinism test hands what its fixed seed produced to
``assert_stored(name, value)``, which compares the sha256 of ``canonical(value, single=True)``
(tests/golden/fingerprint.py: floats by the bits of their single-precision rounding, as the demo flight's state
fields, since the last bits of a double differ between CPUs) with the entry ``name`` in ``seeded_runs.json``
beside this file. Each entry records the test that made it and the numpy/scipy/pymavlink versions it was made
with; a mismatch names them.

Regenerate, only in a commit that says why they changed (``make fingerprints`` does this and the demo flight)::

    .venv/bin/python -m tests.golden.seeded --write       # reruns every test recorded in the file
    AET_REGEN_FINGERPRINTS=1 .venv/bin/python -m pytest tests/sim/test_world.py   # or chosen tests (a new entry)

With ``AET_REGEN_FINGERPRINTS=1`` set, ``assert_stored`` writes the entry instead of comparing.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

from tests.golden.fingerprint import ROOT, canonical, library_versions, version_note

STORE = Path(__file__).with_name("seeded_runs.json")
REGEN_ENV = "AET_REGEN_FINGERPRINTS"


def _load() -> dict[str, Any]:
    if not STORE.exists():
        return {}
    data: dict[str, Any] = json.loads(STORE.read_text(encoding="utf-8"))
    return data


def _current_test() -> str:
    current = os.environ.get("PYTEST_CURRENT_TEST", "")
    return current.rsplit(" (", 1)[0]


def assert_stored(name: str, value: Any) -> None:
    """``value`` hashes to the stored fingerprint ``name`` (or, with AET_REGEN_FINGERPRINTS=1, becomes it)."""
    digest = hashlib.sha256(canonical(value, single=True)).hexdigest()
    entries = _load()
    if os.environ.get(REGEN_ENV) == "1":
        entries[name] = {"sha256": digest, "test": _current_test(), "libraries": library_versions()}
        STORE.write_text(json.dumps(entries, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        return
    entry = entries.get(name)
    assert entry is not None, f"no stored fingerprint {name!r}: run this test once with {REGEN_ENV}=1"
    assert digest == entry["sha256"], (f"seeded run {name!r}: stored {entry['sha256']}, this run {digest}; "
                                       + version_note(entry))


def main(argv: list[str] | None = None) -> int:
    import argparse

    import pytest

    p = argparse.ArgumentParser(prog="python -m tests.golden.seeded", description=__doc__.split("\n\n")[0])
    p.add_argument("--write", action="store_true", required=True, help=f"rerun the recorded tests, rewriting {STORE}")
    p.parse_args(argv)
    tests = sorted({entry["test"] for entry in _load().values()})
    os.environ[REGEN_ENV] = "1"
    code = int(pytest.main(["-q", "-p", "no:cacheprovider", "--rootdir", str(ROOT), *tests]))
    if code != 0:
        print(f"some recorded tests failed or moved; rerun them with {REGEN_ENV}=1", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
