"""``aet-plot FILE.mcap [--out DIR]``: the paper's figures of one recorded run, as PNG files.

  aet-plot runs/20261225-095530-sim.mcap               figures into runs/20261225-095530-sim-plots/
  aet-plot FILE --out figs                              into figs/

Prints each file written, and each figure skipped with the reason (a recording without what it needs).
Exit codes: 0 figures written; 2 the file cannot be read as a recording (not an MCAP, truncated before any state).
A recording with a torn tail (kill -9) is plotted up to where it ends, with a warning.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aet_rt.plot.figures import FIGURES, Skip
from aet_rt.plot.figures_run import modes, timing
from aet_rt.plot.series import read_plot_data
from aet_rt.replay.errors import ReplayError

ALL = (*FIGURES, ("timing", timing), ("modes", modes))


def _parser() -> argparse.ArgumentParser:
    doc = __doc__.split("\n\n", 1)
    p = argparse.ArgumentParser(prog="aet-plot", description=doc[0], epilog=doc[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("recording", type=Path, help="an MCAP left by aet-run")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="directory for the PNGs (default: beside the recording, <stem>-plots/)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        data = read_plot_data(args.recording)
    except ReplayError as exc:
        print(f"aet-plot: {exc}", file=sys.stderr)
        return 2
    if data.torn:
        print(f"aet-plot: warning: {args.recording} has no summary (torn tail?): plotted up to "
              f"{data.end_s:.3f} s", file=sys.stderr)
    out: Path = args.out or args.recording.with_name(args.recording.stem + "-plots")
    out.mkdir(parents=True, exist_ok=True)
    for name, make in ALL:
        try:
            print(make(data, out))
        except Skip as why:
            print(f"skipped {name}: {why}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
