"""Fuzz every protocol parser and dissector, the YAML config loader, the operator command parser and the HIL fault
port's line handler (``text_targets.py``: one whole input per call, its typed refusal expected); print one JSON
summary.

    python tools/fuzz/run.py --inputs 1000000 [--jobs 2] [--only mavlink] [--engine atheris]

Default engine: a seeded mutational driver (``mutate.py``) over valid frames from the captures. Each input
goes, split at random points, into a long-lived parser (state carries across inputs, as on a real link;
renewed every ``--reset`` inputs, half of them driven by ``feed`` and half by ``feed_events``). Checked per
input: no exception escapes, no input takes longer than ``--time-bound`` seconds (SIGALRM), event offsets are
in stream order and inside the bytes fed, the parser's internal byte buffers stay under ``--buffer-limit``,
dissector records serialise with aet-decode's JSON writer. Peak RSS comes from ``resource``.
``--engine atheris`` runs the same checks under libFuzzer's coverage-guided mutator, one process per target.
Exit status 1 if anything failed.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from itertools import pairwise
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
for path in (str(ROOT), str(HERE)):
    if path not in sys.path:
        sys.path.insert(0, path)

from mutate import Mutator  # noqa: E402
from targets import Target, all_targets  # noqa: E402

from aet_rt.cli.decode import to_json  # noqa: E402
from aet_rt.transport.paths import ensure_private_dir  # noqa: E402

MAX_EXAMPLES = 5


class Hang(Exception):
    """An input took longer than the time bound."""


class Violation(Exception):
    """A parser broke the stream contract (offsets, buffer bound)."""


def _alarm(_signum: int, _frame: object) -> None:
    raise Hang


def buffered_bytes(obj: Any, depth: int = 3) -> int:
    """Bytes held in byte buffers inside a parser (its own attributes and those of its parts)."""
    total = 0
    for value in _attributes(obj):
        if isinstance(value, bytes | bytearray | memoryview):
            total += len(value)
        elif depth and type(value).__module__.startswith(("protocols", "pymavlink")):
            total += buffered_bytes(value, depth - 1)
    return total


def _attributes(obj: Any) -> list[Any]:
    values = list(getattr(obj, "__dict__", {}).values())
    for cls in type(obj).__mro__:
        for slot in getattr(cls, "__slots__", ()):
            if hasattr(obj, slot):
                values.append(getattr(obj, slot))
    return values


class Harness:
    """One target's parser state across inputs, and the contract checks."""

    def __init__(self, target: Target, buffer_limit: int) -> None:
        self.target = target
        self.buffer_limit = buffer_limit
        self.instances = 0
        self.events = 0
        self.max_buffered = 0
        self.renew()

    def renew(self) -> None:
        self.parser = self.target.make()
        self.use_events = not self.target.records and self.instances % 2 == 1
        self.instances += 1
        self.consumed = 0
        self.last_offset = 0

    def run(self, pieces: list[bytes], flush: bool) -> None:
        if self.target.call:
            self.parser(b"".join(pieces))
            self.events += 1
            return
        for piece in pieces:
            out = self.parser.feed_events(piece) if self.use_events else self.parser.feed(piece)
            self.consumed += len(piece)
            self._check(out)
        if flush:
            self._check(self.parser.flush())
            self.renew()
        held = buffered_bytes(self.parser)
        self.max_buffered = max(self.max_buffered, held)
        if held > self.buffer_limit:
            raise Violation(f"parser holds {held} bytes (limit {self.buffer_limit})")

    def _check(self, out: list[Any]) -> None:
        self.events += len(out)
        if not (self.use_events or self.target.records):
            return
        for item in out:
            if self.target.records:
                to_json(item)
                offset = item["offset"]
            else:
                offset = item.offset
            if not self.last_offset <= offset < max(self.consumed, 1):
                raise Violation(f"offset {offset} out of order or range (last {self.last_offset}, fed {self.consumed})")
            self.last_offset = offset


def _split(data: bytes, rng: random.Random) -> list[bytes]:
    cuts = sorted(rng.randrange(len(data) + 1) for _ in range(rng.randrange(0, 4)))
    bounds = [0, *cuts, len(data)]
    return [data[a:b] for a, b in pairwise(bounds)]


def _failure(kind: str, data: bytes, exc: BaseException) -> dict[str, Any]:
    where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    return {"kind": kind, "error": f"{type(exc).__name__}: {exc}", "input_hex": data[:512].hex(),
            "where": f"{where.filename}:{where.lineno}" if where else None}


def fuzz_target(target: Target, inputs: int, seed: int, time_bound: float, buffer_limit: int,
                reset: int) -> dict[str, Any]:
    rng = random.Random(f"{seed}:{target.name}")
    started = time.perf_counter()
    seeds = target.seeds()
    mutator = Mutator(seeds, rng)
    harness = Harness(target, buffer_limit)
    counts = {"exceptions": 0, "hangs": 0, "violations": 0}
    examples: list[dict[str, Any]] = []
    slowest = 0.0
    total_bytes = 0
    if time_bound > 0:
        previous = signal.signal(signal.SIGALRM, _alarm)
    for i in range(inputs):
        data = mutator.next()
        total_bytes += len(data)
        flush = (i + 1) % reset == 0 or rng.random() < 0.01
        t0 = time.perf_counter()
        if time_bound > 0:
            signal.setitimer(signal.ITIMER_REAL, time_bound)
        try:
            harness.run(_split(data, rng), flush)
        except Hang as exc:
            counts["hangs"] += 1
            _keep(examples, _failure("hang", data, exc))
            harness.renew()
        except Violation as exc:
            counts["violations"] += 1
            _keep(examples, _failure("violation", data, exc))
            harness.renew()
        except Exception as exc:
            counts["exceptions"] += 1
            _keep(examples, _failure("exception", data, exc))
            harness.renew()
        finally:
            if time_bound > 0:
                signal.setitimer(signal.ITIMER_REAL, 0)
        slowest = max(slowest, time.perf_counter() - t0)
    if time_bound > 0:
        signal.signal(signal.SIGALRM, previous)
    seconds = time.perf_counter() - started
    return {
        "target": target.name,
        "inputs": inputs,
        "seeds": len(seeds),
        "bytes": total_bytes,
        "events": harness.events,
        **counts,
        "max_input_ms": round(slowest * 1e3, 3),
        "max_buffered_bytes": harness.max_buffered,
        "inputs_per_s": round(inputs / seconds) if seconds else None,
        "seconds": round(seconds, 2),
        "peak_rss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
        "failures": examples,
    }


def _keep(examples: list[dict[str, Any]], failure: dict[str, Any]) -> None:
    if len(examples) < MAX_EXAMPLES:
        examples.append(failure)


def _select(only: list[str] | None) -> list[Target]:
    targets = all_targets()
    if only:
        targets = [t for t in targets if any(o.lower() in t.name.lower() for o in only)]
    return targets


def _job(args: tuple[str, int, int, float, int, int]) -> dict[str, Any]:
    name, inputs, seed, bound, limit, reset = args
    target = next(t for t in all_targets() if t.name == name)
    try:
        return fuzz_target(target, inputs, seed, bound, limit, reset)
    except Exception as exc:  # the target could not even be built (missing module, bad seeds)
        return {"target": name, "inputs": 0, "exceptions": 1, "hangs": 0, "violations": 0,
                "failures": [{"kind": "setup", "error": f"{type(exc).__name__}: {exc}"}]}


def run_mutational(args: argparse.Namespace) -> list[dict[str, Any]]:
    jobs = [(t.name, args.inputs, args.seed, args.time_bound, args.buffer_limit, args.reset)
            for t in _select(args.only)]
    if args.jobs > 1:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
            return pool.map(_job, jobs, chunksize=1)
    return [_job(job) for job in jobs]


def run_atheris(args: argparse.Namespace) -> list[dict[str, Any]]:
    """One libFuzzer process per target; its final stats are parsed from stderr."""
    results = []
    artifacts = artifacts_dir(args.artifacts)
    print(f"fuzz: crash artifacts go to {artifacts}", file=sys.stderr)
    for target in _select(args.only):
        with tempfile.TemporaryDirectory() as corpus:
            for i, seed in enumerate(target.seeds()[:200]):
                Path(corpus, f"seed{i}").write_bytes(seed)
            cmd = [sys.executable, __file__, "--atheris-target", target.name, "--", f"-runs={args.inputs}",
                   "-max_len=2048", f"-timeout={max(1, int(args.time_bound))}", "-rss_limit_mb=2048",
                   f"-seed={args.seed or 1}", "-print_final_stats=1", f"-artifact_prefix={artifacts}/", corpus]
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        stats = dict(line[6:].split(":", 1) for line in done.stderr.splitlines()
                     if line.startswith("stat::") and line.count(":") >= 3)
        failed = done.returncode != 0
        results.append({
            "target": target.name, "engine": "atheris", "inputs": int(stats.get("number_of_executed_units", 0)),
            "exceptions": int(failed), "hangs": int("timeout" in done.stderr.lower() and failed), "violations": 0,
            "peak_rss_kib": int(stats.get("peak_rss_mb", 0)) * 1024,
            "failures": [{"kind": "atheris", "error": _atheris_error(done.stdout + done.stderr)}] if failed else [],
        })
    return results


def artifacts_dir(configured: Path | None) -> Path:
    """Where libFuzzer writes crashing inputs: the configured directory (made 0700, refused unless ours alone),
    else a fresh private one (``mkdtemp``). Never a fixed name in the shared temporary directory, where another
    user could plant the directory or a symlink at a crash file's name."""
    if configured is None:
        return Path(tempfile.mkdtemp(prefix="aet-fuzz-artifacts-"))
    return ensure_private_dir(configured)


def _atheris_error(stderr: str) -> str:
    """The Python exception and the crash file from libFuzzer's report."""
    lines = stderr.splitlines()
    start = next((i for i, line in enumerate(lines) if "Uncaught Python exception" in line), None)
    crash = [line for line in lines if "Test unit written to" in line]
    shown = lines[start : start + 12] if start is not None else lines[-12:]
    return "\n".join(shown + crash)


def atheris_child(name: str, libfuzzer_args: list[str], time_bound: float, buffer_limit: int) -> None:
    import atheris

    with atheris.instrument_imports(include=["protocols", "aet_rt.config", "aet_rt.control", "aet_rt.hil", "yaml"]):
        import yaml  # noqa: F401

        import aet_rt.config
        import aet_rt.control.commands
        import aet_rt.hil.faults  # noqa: F401
        import protocols.mavlink
        import protocols.sts
        import protocols.witmotion  # noqa: F401
    target = next(t for t in all_targets() if t.name == name)
    harness = Harness(target, buffer_limit)

    def one_input(data: bytes) -> None:
        if not data:
            return
        cut = data[0] % (len(data) + 1)
        harness.run([data[1:cut], data[cut:]], flush=data[-1] == 0)

    atheris.Setup([sys.argv[0], *libfuzzer_args], one_input)
    atheris.Fuzz()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Fuzz every aet-rt protocol parser.")
    parser.add_argument("--inputs", type=float, default=10_000, help="inputs per target (1e6 for `make fuzz`)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=1, help="targets fuzzed in parallel processes")
    parser.add_argument("--only", action="append", help="substring of target names to fuzz (repeatable)")
    parser.add_argument("--time-bound", type=float, default=2.0, help="seconds one input may take (0: unchecked)")
    parser.add_argument("--buffer-limit", type=int, default=16_384, help="bytes a parser may hold")
    parser.add_argument("--reset", type=int, default=5_000, help="inputs before a parser is flushed and renewed")
    parser.add_argument("--engine", choices=["mutational", "atheris"], default="mutational")
    parser.add_argument("--artifacts", type=Path, default=None, metavar="DIR",
                        help="atheris: directory for crashing inputs (default: a new private temporary directory)")
    parser.add_argument("--atheris-target", help=argparse.SUPPRESS)
    args, rest = parser.parse_known_args(argv)
    args.inputs = int(args.inputs)
    if args.atheris_target:
        atheris_child(args.atheris_target, [a for a in rest if a != "--"], args.time_bound, args.buffer_limit)
        return 0
    started = time.perf_counter()
    results = run_atheris(args) if args.engine == "atheris" else run_mutational(args)
    failed = sum(r["exceptions"] + r["hangs"] + r["violations"] for r in results)
    summary = {
        "engine": args.engine,
        "seed": args.seed,
        "inputs_per_target": args.inputs,
        "targets": len(results),
        "failed_inputs": failed,
        "ok": failed == 0 and bool(results),
        "peak_rss_kib": max((r.get("peak_rss_kib", 0) for r in results), default=0),
        "seconds": round(time.perf_counter() - started, 1),
        "results": results,
    }
    print(json.dumps(summary, indent=1))
    return 0 if summary["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
