"""``aet-replay FILE.mcap``: re-run the runtime stack from a recording and compare its outputs bit for bit.

  aet-replay runs/20261225-095530-sim.mcap                   "identical" (exit 0) or the first divergence (exit 1)
  aet-replay FILE --until 5                                  the first 5 s of recording time only
  aet-replay FILE --set control.uav.position_kp_per_s=1.5    what if: how the outputs differ (exit 0)

Exit codes: 0 identical (or, with --set, the replay ran and its differences are printed); 1 a divergence;
2 the recording cannot be replayed (unreadable, lacks an input, or --set names no config key).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from aet_rt.replay.compare import ChannelDiff
from aet_rt.replay.errors import ReplayError
from aet_rt.replay.reader import read_recording
from aet_rt.replay.run import ReplayResult, replay


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a number of seconds") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text}: not a positive number of seconds")
    return value


def _parser() -> argparse.ArgumentParser:
    doc = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog="aet-replay", description=doc[0], epilog=doc[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("recording", type=Path, help="an MCAP left by aet-run")
    p.add_argument("--until", type=_seconds, default=None, metavar="T", help="stop after T s of recording time")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="change a config key (dotted path, e.g. control.uav.position_kp_per_s=1.5; repeatable): "
                        "report how the outputs differ instead of failing")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        result = replay(read_recording(args.recording), until=args.until, overrides=args.overrides)
    except ReplayError as exc:
        print(f"aet-replay: {exc}", file=sys.stderr)
        return 2
    lines = _what_if(result) if args.overrides else _exact(result)
    print("\n".join(lines))
    if args.overrides:
        return 0
    return 0 if result.identical else 1


def _exact(result: ReplayResult) -> list[str]:
    summary = f"({result.compared} outputs compared over {result.simulated_s:.3f} s)"
    if result.identical:
        return [f"identical {summary}"]
    lines = [f"first divergence: {d.line()}" for d in result.divergences[:1]]
    lines += [f"  then: {d.line()}" for d in result.divergences[1:6]]
    if len(result.divergences) > 6:
        lines.append(f"  … {len(result.divergences) - 6} more channels differ")
    if result.replies_differing:
        lines.append(f"{result.replies_differing} operator replies differ from the recorded ones")
    return [*lines, f"diverged {summary}"]


def _what_if(result: ReplayResult) -> list[str]:
    if result.identical:
        return [f"identical: the change made no difference ({result.compared} outputs compared)"]
    lines = [f"{len(result.diffs)} channels differ ({result.compared} outputs compared over "
             f"{result.simulated_s:.3f} s):"]
    for topic, diff in sorted(result.diffs.items(), key=lambda kv: (kv[1].first.t, kv[0])):
        lines.append(_channel_line(topic, diff))
    return lines


def _channel_line(topic: str, diff: ChannelDiff) -> str:
    worst = sorted(diff.max_abs.items(), key=lambda kv: -kv[1])[:3]
    spread = ", ".join(f"{name} max |Δ| {value:.6g}" for name, value in worst) or f"first at {diff.first.field}"
    return f"  {topic}: from t={diff.first.t:.6f} s, {diff.differing} messages differ; {spread}"


if __name__ == "__main__":
    raise SystemExit(main())
