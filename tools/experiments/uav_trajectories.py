"""Paper experiment: the UAV flies circle / rectangle / heart / figure-eight with the arm held bent.

Position RMSE per shape (goal ≤ 5 cm) against the planned path (planning.shapes), flown by our
UavPositionController with the path's velocity/acceleration feed-forward and the held arm's COM moment as a
body-torque feed-forward (from the shape the encoders read back).
The arm bends first while the UAV holds; the path starts when the arm has settled.
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from aet_rt.control.uav import UavReference
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.planning.shapes import PathOptions, circle, figure_eight, heart, rectangle
from tools.experiments.cosim import CoSim, Recorder, finish, measured_arm_feed_forward, pyplot, rmse

GOAL_M = 0.05
ALTITUDE_M = 1.5
ARM_SETTLE_S = 6.0  # the arm bends while the UAV holds, then the path starts
BENT_DEG = (30.0, 45.0, 45.0)  # bending of sections 1-3 in the β = 0 plane while flying


def make_path(name: str) -> Any:
    o = PathOptions(altitude_m=ALTITUDE_M, ramp_s=2.0, laps=1)
    if name == "circle":
        return circle(1.0, 12.0, o)
    if name == "figure_eight":
        return figure_eight(1.2, 14.0, o)
    if name == "heart":
        return heart(1.0, 16.0, o)
    # corners as stops: the MINCO rectangle without them rounds the 2 × 1.2 m box into a bulging loop
    return rectangle(2.0, 1.2, 16.0, stop_at_corners=True, altitude_m=ALTITUDE_M)


def path_duration(path: Any) -> float:
    d = path.duration
    return float(d) if d is not None else 20.0


def bent_shape() -> ArmConfiguration:
    w = np.zeros((3, 2))
    w[:, 0] = -np.radians(BENT_DEG)
    return ArmConfiguration(w)


def run(name: str, seconds: float | None, settle_s: float = 6.0) -> dict[str, Any]:
    sim = CoSim(torque_ff=True)
    path = make_path(name)
    start = path.setpoint(0.0)
    sim.world.quad.state.position_m = start.position_m.copy()
    sim.hold = start.position_m.copy()
    shape = bent_shape()
    sim.arm.desired_shape = shape
    sim.arm_feed_forward = lambda t: measured_arm_feed_forward(sim)
    total = settle_s + path_duration(path)
    if seconds is not None:
        total = min(total, seconds)

    def setpoint(t: float) -> UavReference:
        if t < settle_s:
            return UavReference(sim.hold, np.zeros(3), np.zeros(3))
        out: UavReference = path.setpoint(t - settle_s)
        return out

    rec = Recorder()

    def tick(s: CoSim) -> None:
        if s.t < settle_s:
            return
        sp = setpoint(s.t)
        rec.add(t=s.t - settle_s, p=s.world.quad.state.position_m.tolist(), p_d=sp.position_m.tolist())

    sim.uav_setpoint, sim.on_tick = setpoint, tick
    sim.run(total)
    return {"shape": name, **rec.rows}


def summary(r: dict[str, Any]) -> dict[str, float]:
    if "p" not in r:
        return {"position_rmse_m": float("nan"), "max_error_m": float("nan"), "duration_s": 0.0}
    e = np.asarray(r["p"]) - np.asarray(r["p_d"])
    n = np.linalg.norm(e, axis=1)
    return {
        "position_rmse_m": rmse(n),
        "max_error_m": float(n.max()),
        "horizontal_rmse_m": rmse(np.linalg.norm(e[:, :2], axis=1)),
        "vertical_rmse_m": rmse(e[:, 2]),
        "duration_s": float(r["t"][-1]),
    }


def plot(runs: list[dict[str, Any]]) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(1, len(runs), figsize=(4 * len(runs), 4))
    for a, r in zip(np.atleast_1d(ax), runs, strict=True):
        if "p" in r:
            p, pd = np.asarray(r["p"]), np.asarray(r["p_d"])
            a.plot(pd[:, 0], pd[:, 1], "k--", lw=1, label="reference")
            a.plot(p[:, 0], p[:, 1], lw=1.2, label="flown")
        a.set_title(r["shape"])
        a.set_aspect("equal")
        a.set_xlabel("x (m)")
        a.legend(fontsize=7)
    np.atleast_1d(ax)[0].set_ylabel("y (m)")
    fig.suptitle(f"UAV trajectories with the arm held bent (α = {BENT_DEG} deg; co-simulation)")
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/experiments"))
    ap.add_argument("--seconds", type=float, default=None, help="cap each run's simulated duration (smoke tests)")
    ap.add_argument("--shapes", default="circle,rectangle,heart,figure_eight")
    ap.add_argument("--arm-settle-s", type=float, default=ARM_SETTLE_S, help="hold while the arm bends")
    args = ap.parse_args(argv)
    names = args.shapes.split(",")
    with ProcessPoolExecutor(2) as pool:
        runs = list(pool.map(run, names, [args.seconds] * len(names), [args.arm_settle_s] * len(names)))
    per_shape = {r["shape"]: summary(r) for r in runs}
    worst = max(v["position_rmse_m"] for v in per_shape.values())
    metrics = {
        "per_shape": per_shape,
        "worst_rmse_m": worst,
        "arm_bent_deg": list(BENT_DEG),
        "state_feedback": "simulator truth (no EKF)",
        "goal_rmse_m": GOAL_M,
    }
    ok = math.isfinite(worst) and worst <= GOAL_M
    return finish("uav_trajectories", args.out, metrics, plot(runs), ok)


if __name__ == "__main__":
    raise SystemExit(main())
