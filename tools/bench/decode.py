"""``aet-decode --summary`` on captures of zero bytes (no frame in them), 1/8/32 MB, every protocol; one JSON object.

Per protocol and size: seconds per MB and the child process's peak RSS (each run is its own process, so the peak
is that run's), and the ratio time(32 MB) / time(1 MB): 32 means linear. ``--sizes 1,8`` for a shorter run.
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

# tools/bench/protocols.py is named like the package: keep this directory off the import path, the repo on it.
_HERE = _Path(__file__).resolve().parent
_sys.path[:] = [p for p in _sys.path if _Path(p or ".").resolve() != _HERE]
_sys.path.insert(0, str(_HERE.parents[1]))

import argparse
import json
import os
import subprocess
import tempfile

from aet_rt.cli.decode import PROTOCOLS

_CHILD = (
    "import sys, time\n"
    "from aet_rt.cli import decode\n"
    "decode.load_dissector(sys.argv[1], None)\n"  # its import is not per-MB work
    "t = time.perf_counter()\n"
    "code = decode.main(['--protocol', sys.argv[1], '--summary', sys.argv[2]])\n"
    "print(time.perf_counter() - t, code, file=sys.stderr)\n"
)


def _one(protocol: str, path: str) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(_HERE.parents[1])}
    proc = subprocess.Popen([_sys.executable, "-c", _CHILD, protocol, path], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stderr is not None
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    seconds, code = err.split()[-2:]
    if proc.returncode != 0 or code != "0":
        raise SystemExit(f"aet-decode --protocol {protocol} failed: {err}")
    return {"seconds": float(seconds), "peak_rss_mb": usage.ru_maxrss / 1024}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", default="1,8,32", help="capture sizes in MB (default 1,8,32)")
    parser.add_argument("--protocols", default=",".join(PROTOCOLS))
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    result: dict[str, object] = {"bench": "decode_zeros", "sizes_mb": sizes}
    with tempfile.TemporaryDirectory(prefix="aet-bench-decode-") as tmp:  # private (0700), removed after
        files = {}
        for mb in sizes:
            files[mb] = os.path.join(tmp, f"zeros_{mb}MB.bin")
            with open(files[mb], "wb") as f:
                f.write(bytes(mb << 20))
        for protocol in args.protocols.split(","):
            runs = {mb: _one(protocol, files[mb]) for mb in sizes}
            entry: dict[str, object] = {
                f"{mb}MB": {"s_per_mb": round(r["seconds"] / mb, 4), "peak_rss_mb": round(r["peak_rss_mb"], 1)}
                for mb, r in runs.items()
            }
            first, last = sizes[0], sizes[-1]
            entry[f"time_ratio_{last}MB_over_{first}MB"] = round(runs[last]["seconds"] / runs[first]["seconds"], 1)
            entry["linear_ratio"] = last / first
            result[protocol] = entry
    print(json.dumps(result))


if __name__ == "__main__":
    main()
