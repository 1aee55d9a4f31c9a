"""Experimental compiled build: compile the pure, strictly typed hot modules with mypyc, in place.

Measured (session 3, 2-core VM): no gain worth its cost on the in-process virtual sim (simcpu 2.08 vs 2.15
CPU-s per sim-s with protocols/ compiled, 2.54 vs 2.58 with the aet_rt modules below too; log sha unchanged)
for a 5-28 min build; the protocol parsers alone gain 1.2-2.7x (tools/bench/protocols.py). Kept as the
reproducible record of what compiles and what does not, not wired into make.

``python tools/mypyc_build.py build`` writes one ``<module>.cpython-*.so`` next to each listed ``.py`` (Python's
import system prefers the extension module over the source in the same directory) plus the group's shared
library at the repository root, and a manifest of the sources' sha256 taken *before* compiling.
``python tools/mypyc_build.py clean`` removes every one of them; ``check`` reports stale ones
(:mod:`aet_rt.compiled` runs the same check at ``aet-run`` and pytest start-up and refuses a stale tree).
Build products (.so, build/) are never committed (see .gitignore).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aet_rt.compiled import (  # noqa: E402  (needs ROOT on the path)
    GROUP,
    compiled_files,
    stale_reasons,
    write_manifest,
)

# Modules mypyc refuses or miscompiles, kept pure (the compiled modules import them like any Python module):
#  - protocols/mavlink/signing.py: VerifyingLink subclasses pymavlink's MAVLink, whose layout mypyc cannot know.
#  - generic dataclasses crash at import, "attribute '__dict__' of 'type' objects is not writable"
#    (mypyc/mypyc#827, open): protocols/stream.py (Located[F]), aet_rt/state/fields.py (FieldKey[T]),
#    aet_rt/state/stamped.py (Stamped[T]);
#  - protocols/mavlink/events.py: MavlinkCounters subclasses stream.ParserCounters, which (pure) has __slots__.
#  - dataclasses with ClassVar defaults get the ClassVar as a field, "non-default argument 'raw' follows default
#    argument" at import: protocols/witmotion/frames.py.
#  - protocols/sts/packets.py: the parsers build its frozen packets with object.__new__ (skipping the dataclass
#    __init__), which a native class refuses: "object.__new__(StatusPacket) is not safe".
#  - protocols/sts/registers.py, protocols/sts/table.py, protocols/witmotion/commands.py: they answer an
#    ill-typed argument (a str value, an int for an enum) with EncodeError, and callers and tests rely on it;
#    compiled, mypyc's own argument check raises TypeError first.
#  - aet_rt/transport/memory.py: MemoryEndpoint subclasses link.LinkBase (pure), and MemoryLink lives in a
#    WeakValueDictionary: a native class supports weak references only under @mypyc_attr(weakrefs=True), which
#    would make mypy_extensions a runtime dependency.
#  - aet_rt/state/records.py: dataclasses with ClassVar defaults (_ARRAYS), as frames.py.
#  - aet_rt/state/errors.py: NotOwner(StateError, PermissionError) and UnknownField(StateError, KeyError):
#    "Inheriting from most builtin types is unimplemented".
EXCLUDED = {
    "protocols/mavlink/signing.py",
    "protocols/stream.py",
    "protocols/mavlink/events.py",
    "protocols/witmotion/frames.py",
    "protocols/sts/packets.py",
    "protocols/sts/registers.py",
    "protocols/sts/table.py",
    "protocols/witmotion/commands.py",
    "aet_rt/transport/memory.py",
    "aet_rt/state/records.py",
    "aet_rt/state/errors.py",
    "aet_rt/state/fields.py",
    "aet_rt/state/stamped.py",
}

AET_RT = [
    "aet_rt/sim/servo_bus/servo.py",
    "aet_rt/sim/servo_bus/motor.py",
    "aet_rt/sim/servo_bus/emulator.py",
    "aet_rt/sim/servo_bus/memory.py",
    "aet_rt/sim/imu/device.py",
    "aet_rt/sim/imu/emulator.py",
    "aet_rt/sim/quadrotor.py",
    "aet_rt/sim/world.py",
    "aet_rt/sim/uart.py",
    "aet_rt/transport/memory.py",
    "aet_rt/transport/base.py",
    "aet_rt/devices/sts_io.py",
    "aet_rt/devices/servo_bus.py",
    "aet_rt/devices/servo_model.py",
    "aet_rt/state/__init__.py",
    "aet_rt/state/errors.py",
    "aet_rt/state/fields.py",
    "aet_rt/state/records.py",
    "aet_rt/state/errors.py",
    "aet_rt/state/stamped.py",
    "aet_rt/state/store.py",
]


def modules(sets: list[str]) -> list[str]:
    """Relative source paths of the chosen module sets (``protocols``, ``aet_rt``), minus EXCLUDED."""
    out: list[str] = []
    if "protocols" in sets:
        out += sorted(str(p.relative_to(ROOT)) for p in (ROOT / "protocols").rglob("*.py"))
    if "aet_rt" in sets:
        out += AET_RT
    return [m for m in out if m not in EXCLUDED]


def build(sources: list[str], opt_level: str, jobs: int) -> int:
    from mypyc.build import mypycify
    from setuptools import setup

    os.chdir(ROOT)
    write_manifest(ROOT, sources)  # hashes of what is about to be compiled, so an edit during the build shows
    ext = mypycify(sources, opt_level=opt_level, group_name=GROUP, target_dir="build/mypyc", multi_file=jobs > 1)
    args = ["build_ext", "--inplace", "--build-temp", "build/mypyc/temp", "--build-lib", "build/mypyc/lib"]
    if jobs > 1:
        args += ["--parallel", str(jobs)]
    setup(name="aet-rt-mypyc", ext_modules=ext, script_args=args, py_modules=[], packages=[])
    return 0


def clean() -> int:
    for path in compiled_files(ROOT):
        path.unlink()
        print(f"removed {path.relative_to(ROOT)}")
    manifest = ROOT / f".{GROUP}-manifest.json"
    if manifest.exists():
        manifest.unlink()
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["build", "clean", "check", "list"])
    ap.add_argument("--sets", default="protocols,aet_rt", help="comma-separated: protocols, aet_rt")
    ap.add_argument("--opt-level", default=os.environ.get("MYPYC_OPT_LEVEL", "3"))
    ap.add_argument("--jobs", type=int, default=1, help="C compiler processes (multi-file build when > 1)")
    a = ap.parse_args(argv)
    sources = modules(a.sets.split(","))
    if a.action == "list":
        print("\n".join(sources))
        return 0
    if a.action == "clean":
        return clean()
    if a.action == "check":
        reasons = stale_reasons(ROOT)
        print("\n".join(reasons) if reasons else "compiled tree up to date (or pure)")
        return 1 if reasons else 0
    clean()
    return build(sources, a.opt_level, a.jobs)


if __name__ == "__main__":
    sys.exit(main())
