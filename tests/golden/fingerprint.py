"""Golden fingerprints of the demo flight: what the simulated vehicle and the runtime did, bit for bit.

One run of ``aet-run --config configs/sim.yaml --virtual --demo`` on the virtual clock, observed at two places:

* **links**: every chunk delivered on every memory link (both ends of every wire: the runtime's drivers and the
  emulators), with its virtual arrival instant, hashed per endpoint;
* **state**: every write to the vehicle state store (sensor records from the drivers, estimates from the
  estimators, set-points from the controllers), with its stamp and validity, hashed per field;

plus the daemon's event log. The hashes are stored in ``demo_flight.json`` beside this file; the test
``test_golden.py`` compares a fresh run with them. A change that alters them on purpose regenerates them::

    .venv/bin/python -m tests.golden.fingerprint --write     (or: make fingerprints)

in a commit of its own that says why. ``--diff`` runs once and prints which links and fields differ.

Link bytes are hashed exactly. State values are hashed with every float rounded to single precision: the last
bits of a double computed by BLAS or libm differ between CPUs running the same libraries (two x86-64 machines
with numpy 2.4.6 gave different ``attitude_target`` doubles from identical inputs, and identical bytes on every
link), and a change of behaviour moves far more than the last bits of a double. Within that, floats are hashed by
their IEEE-754 bits, so the fingerprints hold for one set of numerical libraries; the file records the numpy,
scipy and pymavlink versions it was made with, and a mismatch names them.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import hashlib
import json
import os
import struct
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).with_name("demo_flight.json")
CONFIG = ROOT / "configs" / "sim.yaml"
DURATION_S = 21.0  # the demo is over at ~19.1 s; the last second idles and the stop zeroes the servos
LIBRARIES = ("numpy", "scipy", "pymavlink")
_pack_double = struct.Struct("<d").pack


class _Hashes:
    """One sha256 and a count per name."""

    def __init__(self) -> None:
        self.digests: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    def add(self, name: str, data: bytes) -> None:
        digest = self.digests.get(name)
        if digest is None:
            digest = self.digests[name] = hashlib.sha256()
            self.counts[name] = 0
        digest.update(data)
        self.counts[name] += 1

    def summary(self) -> dict[str, dict[str, Any]]:
        return {name: {"sha256": self.digests[name].hexdigest(), "count": self.counts[name]}
                for name in sorted(self.digests)}


def canonical(value: Any, single: bool = False) -> bytes:
    """A byte string that is equal for two values exactly when they are equal bit for bit (floats by their bits,
    arrays by dtype, shape and contents, records by class and members); with ``single``, floats are compared
    after rounding to single precision (see the module's docstring)."""
    out = bytearray()
    _canon(value, out, single)
    return bytes(out)


def _canon(value: Any, out: bytearray, single: bool = False) -> None:
    if isinstance(value, bool) or value is None:
        out += repr(value).encode()
    elif isinstance(value, enum.Enum):
        out += f"{type(value).__name__}.{value.name}".encode()
    elif isinstance(value, float):
        out += b"f" + (np.float32(value).tobytes() if single else _pack_double(value))
    elif isinstance(value, int):
        out += b"i" + str(value).encode()
    elif isinstance(value, str):
        out += b"s" + str(len(value)).encode() + b":" + value.encode()
    elif isinstance(value, bytes):
        out += b"b" + str(len(value)).encode() + b":" + value
    elif isinstance(value, np.ndarray):
        out += f"a{value.dtype.str}{value.shape}".encode()
        rounded = value.astype(np.float32) if single and value.dtype.kind == "f" else value
        out += np.ascontiguousarray(rounded).tobytes()
    elif isinstance(value, np.generic):
        _canon(value.item(), out, single)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        out += type(value).__name__.encode() + b"("
        for f in dataclasses.fields(value):
            _canon(getattr(value, f.name), out, single)
            out += b","
        out += b")"
    elif isinstance(value, tuple | list):
        out += b"("
        for item in value:
            _canon(item, out, single)
            out += b","
        out += b")"
    elif isinstance(value, Mapping):
        out += b"{"
        for key in sorted(value, key=repr):
            _canon(key, out, single)
            out += b":"
            _canon(value[key], out, single)
            out += b","
        out += b"}"
    else:
        raise TypeError(f"no canonical form for {type(value).__qualname__}: teach tests/golden/fingerprint.py")


@dataclasses.dataclass
class Observation:
    """What one observed run produced."""

    links: _Hashes
    state: _Hashes
    log: str

    def summary(self) -> dict[str, Any]:
        return {
            "links": self.links.summary(),
            "state": self.state.summary(),
            "log": {"sha256": hashlib.sha256(self.log.encode()).hexdigest(), "lines": self.log.count("\n")},
        }


@contextmanager
def observing(links: _Hashes, state: _Hashes) -> Iterator[None]:
    """Tap every memory-link delivery and every state-store write for the duration of the block."""
    import asyncio

    from aet_rt.state.store import StateStore
    from aet_rt.transport.memory import MemoryEndpoint

    deliver: Callable[..., None] = MemoryEndpoint._deliver
    write: Callable[..., None] = StateStore._write

    def tapped_deliver(endpoint: MemoryEndpoint, chunk: Any) -> None:
        now = _pack_double(asyncio.get_running_loop().time())
        if isinstance(chunk, bytes):
            links.add(endpoint.name, now + str(len(chunk)).encode() + b":" + chunk)
        else:  # a burst: each frame with its own arrival instant
            for when, data in chunk:
                links.add(endpoint.name, now + _pack_double(when) + str(len(data)).encode() + b":" + data)
        deliver(endpoint, chunk)

    def tapped_write(store: StateStore, slot: int, key: Any, value: Any, stamp: float, valid: bool) -> None:
        write(store, slot, key, value, stamp, valid)
        state.add(str(key), _pack_double(float(stamp)) + repr(bool(valid)).encode() + canonical(value, single=True))

    MemoryEndpoint._deliver = tapped_deliver  # type: ignore[method-assign]
    StateStore._write = tapped_write  # type: ignore[method-assign]
    try:
        yield
    finally:
        MemoryEndpoint._deliver = deliver  # type: ignore[method-assign]
        StateStore._write = write  # type: ignore[method-assign]


def observe_demo(log_path: Path) -> Observation:
    """Fly the demo on the virtual clock with every delivery and state write observed."""
    from aet_rt.app.main import main

    links, state = _Hashes(), _Hashes()
    with observing(links, state):
        code = main(["--config", str(CONFIG), "--virtual", "--duration", str(DURATION_S), "--demo",
                     "--log", str(log_path), "--record-dir", str(log_path.parent)])  # recorded: it changes nothing
    if code != 0:
        raise RuntimeError(f"aet-run exited {code}")
    # The log names the config by the path it was given; where the checkout lies is not the vehicle's behaviour.
    log = log_path.read_text(encoding="utf-8").replace(f"{ROOT}{os.sep}", "")
    return Observation(links, state, log)


def library_versions() -> dict[str, str]:
    return {name: metadata.version(name) for name in LIBRARIES}


def stored() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(GOLDEN.read_text(encoding="utf-8"))
    return data


def differences(expected: Mapping[str, Any], got: Mapping[str, Any]) -> list[str]:
    """One line per link, field or log whose hash or count differs (empty: identical)."""
    lines = []
    for part in ("links", "state"):
        want, have = expected[part], got[part]
        for name in sorted(set(want) | set(have)):
            if want.get(name) != have.get(name):
                lines.append(f"{part} {name}: stored {want.get(name)}, this run {have.get(name)}")
    if expected["log"] != got["log"]:
        lines.append(f"log: stored {expected['log']}, this run {got['log']}")
    return lines


def version_note(expected: Mapping[str, Any]) -> str:
    here = library_versions()
    made = expected.get("libraries", {})
    changed = [f"{n} {made.get(n)} → {here[n]}" for n in LIBRARIES if made.get(n) != here[n]]
    if not changed:
        return "same numpy/scipy/pymavlink as when stored: the behaviour changed"
    return ("the numerical libraries differ from those the fingerprints were made with (" + ", ".join(changed)
            + "): if nothing else changed, regenerate with `make fingerprints` and say so in the commit")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.golden.fingerprint", description=__doc__.split("\n\n")[0])
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", action="store_true", help=f"run the demo and store its fingerprints in {GOLDEN}")
    mode.add_argument("--diff", action="store_true", help="run the demo and list what differs from the stored ones")
    args = p.parse_args(argv)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        got = observe_demo(Path(tmp) / "demo.log").summary()
    if args.write:
        data = {"run": f"aet-run --config configs/sim.yaml --virtual --demo --duration {DURATION_S:g}",
                "libraries": library_versions(), **got}
        GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        print(f"wrote {GOLDEN.relative_to(ROOT)}: {len(got['links'])} links, {len(got['state'])} state fields")
        return 0
    diff = differences(stored(), got)
    print("\n".join(diff) if diff else "identical")
    if diff:
        print(version_note(stored()))
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
