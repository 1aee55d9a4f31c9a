"""``aet-calibrate``: fit the arm calibration block from logs in the authors' CSV format, scored on held-out data.

    aet-calibrate LOG... [--holdout LOG]... [--lofo] [--model NAME]... [--write configs/vehicle.yaml]

Scores are the angle between modelled and IMU gravity directions per end disk (mean/median/p95, degrees), before
(ideal eq.-(3) map in the logs' conventions; the authors' solver; the authors' logged estimate where the log has
it) and after, always on data the fit did not see: ``--holdout`` files, every file in turn (``--lofo``), or,
with neither, the odd 10-s blocks of every log.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

from aet_rt.config.calibration import LOG_CONVENTIONS, ArmCalibration
from aet_rt.kinematics.calibration import MODELS, FitResult
from aet_rt.kinematics.calibration_errors import CalibrationError
from aet_rt.kinematics.calibration_run import (
    HeldOutScore,
    PreparedLog,
    authors_solver,
    block_mask,
    fit_on,
    fold_std,
    leave_one_file_out,
    prepare,
    score,
    with_record,
)
from aet_rt.kinematics.calibration_yaml import write_calibration
from aet_rt.kinematics.logs import ArmLog, load_log

DEFAULT_RADIUS_MM = 25.0
DEFAULT_MODEL = "drag+hyst+delay"  # chosen by leave-one-file-out (aet_rt/kinematics/calibration.py)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _check_inputs(args: argparse.Namespace, logs: list[ArmLog]) -> None:
    """What would otherwise fail after minutes of fitting, or inside numpy."""
    if args.write is not None and not args.write.is_file():
        raise CalibrationError(f"--write {args.write}: not an existing vehicle YAML")
    if args.lofo and len(logs) + len(args.holdout) < 2:
        raise CalibrationError("--lofo needs at least two logs (one is held out at a time)")
    if args.holdout or args.lofo:
        return
    for log in logs:  # scored on its odd 10-s blocks
        if log.t_s[-1] - log.t_s[0] <= 10.0:
            span = float(log.t_s[-1] - log.t_s[0])
            raise CalibrationError(
                f"{log.path}: {span:.1f} s long: its odd 10-s blocks, held out for the score, are empty "
                "(use a longer log, --holdout or --lofo)"
            )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aet-calibrate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", type=Path, help="logs to fit (authors' CSV format)")
    p.add_argument("--holdout", action="append", type=Path, default=[], metavar="LOG",
                   help="log to score on, never fitted (repeatable)")
    p.add_argument("--lofo", action="store_true", help="leave-one-file-out over all logs given")
    p.add_argument("--model", action="append", choices=sorted(MODELS), metavar="NAME",
                   help=f"parameter set, repeat to compare (default {DEFAULT_MODEL}): {', '.join(sorted(MODELS))}")
    p.add_argument("--base", choices=("authors", "ideal"), default="authors",
                   help="start and prior of the fit: the authors' solver or the ideal eq.-(3) map (default authors)")
    p.add_argument("--vehicle", type=Path, help="vehicle YAML for the tendon radii (default 25 mm)")
    p.add_argument("--step", type=_positive, default=8, help="use every STEP-th sample in the cost (default 8)")
    p.add_argument("--prior-weight", type=float, default=1.0,
                   help="weight of the pull towards the base (default 1, a value chosen by LOFO)")
    p.add_argument("--no-audit", action="store_true", help="skip the per-log column-sign audit")
    p.add_argument("--write", type=Path, metavar="VEHICLE_YAML",
                   help="replace this vehicle YAML's calibration block with the fit (of the last --model)")
    return p


def _radii(vehicle: Path | None) -> tuple[float, float, float]:
    if vehicle is None:
        return (DEFAULT_RADIUS_MM,) * 3
    try:
        tree = yaml.safe_load(vehicle.read_text(encoding="utf-8"))
        secs = tree["vehicle"]["arm"]["sections"]
        r = [float(s["tendon_radius_mm"]) for s in secs]
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(f"{vehicle}: no vehicle.arm.sections[*].tendon_radius_mm ({exc})") from None
    if len(r) != 3:
        raise CalibrationError(f"{vehicle}: expected 3 sections, got {len(r)}")
    return (r[0], r[1], r[2])


def _print_score(s: HeldOutScore, out: list[str]) -> None:
    flip = f"  [column sign reversed in this log: motor {', '.join(str(j + 1) for j in s.flips)}]" if s.flips else ""
    if s.turned:
        flip += f"  [IMU turned 180° about its axis in this log: disk {', '.join(str(i + 1) for i in s.turned)}]"
    out.append(f"  held out {s.name}{flip}")
    out.append(f"    ideal map       {s.ideal.line()}")
    out.append(f"    authors' solver {s.authors_solver.line()}")
    if s.authors_logged is not None:
        out.append(f"    authors' logged {s.authors_logged.line()}")
    out.append(f"    calibrated      {s.after.line()}")


def _params(res: FitResult, out: list[str], folds: Sequence[FitResult]) -> None:
    jack = fold_std(folds)
    note = " (formal ± , then ± over the leave-one-file-out fits)" if jack is not None else " (formal ±)"
    out.append(f"  {res.n_parameters} parameters{note}:")
    for k, (p, x, s) in enumerate(zip(res.params, res.x, res.std, strict=True)):
        extra = "" if jack is None else f"  ± {jack[k]:.4f}"
        out.append(f"    {p.name:42s} {x:9.4f} ± {s:.4f}{extra}")


def _pooled(scores: Sequence[HeldOutScore]) -> str:
    m = np.mean(np.stack([s.after.mean for s in scores]), axis=0)
    a = np.mean(np.stack([s.authors_solver.mean for s in scores]), axis=0)
    wins = sum(bool(np.all(s.after.mean < s.authors_solver.mean)) for s in scores)
    return (
        f"mean of per-file means {'/'.join(f'{v:.2f}' for v in m)} (authors' solver {'/'.join(f'{v:.2f}' for v in a)});"
        f" better than the authors on every disk in {wins}/{len(scores)} held-out files"
    )


def _run_model(
    model: str, args: argparse.Namespace, fit_logs: list[PreparedLog], held: list[PreparedLog], radius: Sequence[float]
) -> tuple[ArmCalibration, list[str]]:
    base = authors_solver() if args.base == "authors" else LOG_CONVENTIONS
    out = [f"model {model} (base: {args.base})"]
    scores: list[HeldOutScore] = []
    folds: list[FitResult] = []
    if args.lofo:
        for s, res in leave_one_file_out(fit_logs + held, base, radius, model, args.step, args.prior_weight):
            _print_score(s, out)
            scores.append(s)
            folds.append(res)
        out.append(f"  LOFO: {_pooled(scores)}")
    if held:
        res = fit_on(fit_logs, base, radius, model, args.step, args.prior_weight)
        scores = [score(res.calibration, h, radius) for h in held]
        for s in scores:
            _print_score(s, out)
    elif not args.lofo:
        halves = [
            PreparedLog(p.log, p.flips, p.fit.rows(block_mask(p.fit.t_s, 10.0, False)), p.score, p.turned)
            for p in fit_logs
        ]
        res = fit_on(halves, base, radius, model, args.step, args.prior_weight)
        for p in fit_logs:
            s = score(res.calibration, p, radius, block_mask(p.score.t_s, 10.0, True))
            _print_score(s, out)
            scores.append(s)
    final = fit_on(fit_logs, base, radius, model, args.step, args.prior_weight)
    _params(final, out, folds)
    names = [h.name for h in held] if held else [p.name for p in fit_logs]
    scheme = "leave-one-file-out" if args.lofo and not held else ("held-out files" if held else "odd 10-s blocks")
    return with_record(final, scores, names, scheme, folds), out


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        radius = _radii(args.vehicle)
        base = authors_solver() if args.base == "authors" else LOG_CONVENTIONS
        loaded = [load_log(p) for p in args.logs]
        _check_inputs(args, loaded)
        fit_logs = prepare(loaded, base, radius, not args.no_audit)
        held = prepare([load_log(p) for p in args.holdout], base, radius, not args.no_audit)
        results = []
        for model in args.model or [DEFAULT_MODEL]:
            cal, lines = _run_model(model, args, fit_logs, held, radius)
            print("\n".join(lines), flush=True)
            results.append(cal)
        if args.write is not None:
            write_calibration(args.write, results[-1])
            print(f"wrote the calibration block of {args.write}")
    except CalibrationError as exc:
        print(f"aet-calibrate: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
