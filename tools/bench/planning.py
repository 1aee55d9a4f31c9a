"""Planning benchmark: MINCO solve (+ adjoint gradient) for M = 10/100/1000 (3-D), min-jerk evaluation,
whole-body IK (arm-only and UAV-moving cases), predicted arm motion.

Prints ONE JSON object. Usage: PYTHONPATH=. python tools/bench/planning.py [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
# tools/bench/protocols.py would shadow the protocols package the config imports: keep this directory off the path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(ROOT))

import numpy as np

from aet_rt.config import load_config
from aet_rt.control.uav import UavReference
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.planning.arm_trajectory import section_swing
from aet_rt.planning.min_jerk import Quintic
from aet_rt.planning.minco import minco_gradient, solve_minco
from aet_rt.planning.rotation import flat_attitude
from aet_rt.planning.whole_body import WholeBodyIk, predicted_arm_motion


def _timed(fn: Callable[[], object], repeat: int) -> dict[str, float]:
    fn()  # warm-up
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    a = np.asarray(t) * 1e3
    return {"median_ms": round(float(np.median(a)), 4), "p99_ms": round(float(np.percentile(a, 99)), 4)}


def bench_minco(repeat: int) -> dict[str, object]:
    rng = np.random.default_rng(1)
    out: dict[str, object] = {}
    for M in (10, 100, 1000):
        start, end = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        q, T = rng.normal(size=(M - 1, 3)), rng.uniform(0.5, 1.5, M)
        solve = partial(solve_minco, start, end, q, T)
        out[f"M{M}"] = {
            "solve": _timed(solve, repeat),
            "solve_and_gradient": _timed(lambda solve=solve: minco_gradient(solve()), repeat),
        }
    return out


def bench_min_jerk(repeat: int) -> dict[str, float]:
    piece = Quintic.from_boundary(np.zeros(3), np.ones(3), 2.0, v0=[0.1, 0, 0])
    one = np.array([0.7])
    batch = np.linspace(0.0, 2.0, 1000)
    single = _timed(lambda: piece.sample(one), repeat)
    many = _timed(lambda: piece.sample(batch), repeat)
    build = _timed(lambda: Quintic.from_boundary(np.zeros(3), np.ones(3), 2.0), repeat)
    return {
        "sample_pvaj_1_time_us": round(single["median_ms"] * 1e3, 2),
        "sample_pvaj_1000_times_us": round(many["median_ms"] * 1e3, 2),
        "build_us": round(build["median_ms"] * 1e3, 2),
    }


def bench_whole_body(model: ArmModel, repeat: int) -> dict[str, object]:
    wb = WholeBodyIk(model)
    plan = UavReference(np.array([0.0, 0.0, 2.0]), np.zeros(3), np.array([1.0, 0.3, 0.0]), 0.3)
    R = flat_attitude(plan.acceleration_m_s2, plan.yaw_rad)
    shape = ArmConfiguration.from_alpha_beta(np.array([0.5, 0.4, 0.3]), np.array([0.3, 1.0, 2.0]))
    target = wb.tool_pose(plan.position_m, R, shape)
    near = target.copy()
    near[:3, 3] += [0.002, -0.001, 0.0]
    far = target.copy()
    far[:3, 3] += [0.5, 0.2, 0.1]
    res_far = wb.solve(far, plan, previous=shape)
    return {
        "arm_only_warm": _timed(lambda: wb.solve(near, plan, previous=shape), repeat),
        "arm_only_cold": _timed(lambda: wb.solve(target, plan), max(10, repeat // 10)),
        "uav_moved_warm": _timed(lambda: wb.solve(far, plan, previous=shape), max(10, repeat // 10)),
        "uav_moved_offset_m": round(res_far.uav_offset_m, 4),
        "uav_moved_success": res_far.success,
    }


def bench_arm_motion(model: ArmModel, repeat: int) -> dict[str, object]:
    tr = section_swing(model, 1, 1.2, cycles=1)
    t = np.arange(0.0, tr.duration, 0.01)
    shapes = tr.shapes(model, t).w
    timing = _timed(lambda: predicted_arm_motion(model, t, shapes), max(10, repeat // 10))
    return {"samples": int(t.shape[0]), **timing}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args()
    model = ArmModel.from_config(load_config(ROOT / "configs" / "vehicle.yaml"))
    print(
        json.dumps(
            {
                "minco_3d": bench_minco(args.repeat),
                "min_jerk": bench_min_jerk(args.repeat),
                "whole_body_ik": bench_whole_body(model, args.repeat),
                "predicted_arm_motion_100hz": bench_arm_motion(model, args.repeat),
            }
        )
    )


if __name__ == "__main__":
    main()
