"""What tests need from outside the repository, found in one place: the authors' logs, tools, optional packages.

**The authors' experiment logs** (the CSV files of arclab-hku/AET's data availability, e.g.
``7-Figure5a-arm_single_config_evaluation.csv``) are looked for in

1. the folder named by the environment variable ``AET_AUTHORS_DATA``, when it is set (then only there);
2. otherwise ``<repo>/../shared/data/authors``, the design notes' folder beside the checkout.

**A test whose data, command-line tool or optional package is missing** skips with a message naming what is
missing and how to provide it; under ``CI=true`` it fails with that message instead. CI runs on a clone with
``../shared`` beside it and the ``[test]`` extras installed, so there a skip would be a test that proved nothing.
Every such check in tests/ goes through ``require_data``, ``require_tool`` or ``require_module`` (or the authors'
shorthands below), never a bare ``pytest.skip``.
"""

from __future__ import annotations

import importlib
import os
import shutil
from pathlib import Path
from types import ModuleType
from typing import NoReturn

import pytest

ROOT = Path(__file__).resolve().parents[1]
AUTHORS_ENV = "AET_AUTHORS_DATA"
_AUTHORS_HOW = (f"set {AUTHORS_ENV} to the folder of the authors' CSV logs, or put them in "
                f"{ROOT.parent / 'shared' / 'data' / 'authors'}")


def in_ci() -> bool:
    return os.environ.get("CI") == "true"


def missing(what: str, how: str) -> NoReturn:
    """Skip the test (fail it under CI=true), saying what is missing and how to provide it."""
    message = f"{what} is missing: {how}"
    if in_ci():
        pytest.fail(f"{message} (CI=true: a missing prerequisite fails instead of skipping)", pytrace=False)
    pytest.skip(message)


def require_data(path: Path, how: str) -> Path:
    """``path`` if it exists; otherwise skip (fail under CI), with ``how`` to provide it."""
    if not path.exists():
        missing(str(path), how)
    return path


def require_tool(name: str) -> str:
    """The full path of the command-line tool ``name``; skip (fail under CI) if it is not on PATH."""
    found = shutil.which(name)
    if found is None:
        missing(f"the command-line tool {name!r}", f"install it so that it is on PATH (Debian: apt-get install {name})")
    return found


def require_module(name: str) -> ModuleType:
    """The module ``name`` of an optional test dependency; skip (fail under CI) if it cannot be imported."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        missing(f"the Python module {name!r} ({exc})", "pip install -e '.[test]'")


def authors_dir() -> Path:
    """The folder of the authors' logs (it may not exist: the tests that need it call ``require_authors``)."""
    explicit = os.environ.get(AUTHORS_ENV)
    return Path(explicit) if explicit else ROOT.parent / "shared" / "data" / "authors"


def require_authors(name: str) -> Path:
    """The authors' file called ``name``; skip (fail under CI) if it is not there."""
    return require_data(authors_dir() / name, _AUTHORS_HOW)


def authors_file(prefix: str) -> Path:
    """The authors' log whose name starts with ``prefix`` (e.g. ``"7-"``); skip (fail under CI) if none."""
    folder = authors_dir()
    hits = sorted(folder.glob(f"{prefix}*.csv")) if folder.is_dir() else []
    if not hits:
        missing(f"the authors' log {prefix}*.csv in {folder}", _AUTHORS_HOW)
    return hits[0]
