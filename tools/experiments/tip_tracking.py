"""Paper experiment: the arm's tip tracks a point fixed in the world through IK while the UAV holds.

At 100 Hz the world target is taken into the arm base frame with the UAV's low-passed pose and solved by
ArmModel.ik_tracker (5-D: position + the start tool axis, warm-started; ``--ik-mode 6d`` pins the whole
orientation); the solution is the arm cascade's desired shape. An outer tip loop integrates the tip error the
*encoders* predict (FK of shape_from_motors), which takes out the cascade's steady length droop under the tendon
load; ``--no-tip-loop`` runs the plain IK. Tip errors are measured on the World's truth: static hold ≤ 5 mm, a
moving target (circle) ≤ 30 mm.
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from aet_rt.kinematics.shape import ArmConfiguration
from tools.experiments.cosim import CoSim, Recorder, finish, measured_arm_feed_forward, pyplot, rmse

STATIC_GOAL_M = 0.005
MOVING_GOAL_M = 0.030
BASE_DEG = (30.0, 40.0, 40.0)
APPROACH_S = 8.0  # reach the start point first (the arm moves ≤ 10 mm/s at the reels)
POSE_FILTER_S = 1.0  # time constant of the UAV pose the world target is taken into the arm frame with
TIP_LOOP_GAIN = 0.4  # 1/s, integral of the encoder-predicted tip error


def base_shape() -> ArmConfiguration:
    w = np.zeros((3, 2))
    w[:, 0] = -np.radians(BASE_DEG)
    return ArmConfiguration(w)


def run(kind: str, seconds: float, radius_m: float, period_s: float, tip_loop: bool,
        mode: str = "5d") -> dict[str, Any]:
    sim = CoSim(torque_ff=True)
    model = sim.world.model
    T_VB = model.T_VB
    T0_B = np.asarray(model.tip_pose(base_shape()))  # start pose in B
    # World target at t = 0 with the UAV at its hover point and level.
    p0_w = sim.hold + (T_VB @ T0_B)[:3, 3]
    R_B = T0_B[:3, :3].copy()
    tracker = model.ik_tracker(mode)
    tracker.reset(base_shape())
    sim.arm.desired_shape = base_shape()
    correction = np.zeros(3)
    rec = Recorder()

    def target_world(t: float) -> np.ndarray[Any, Any]:
        if kind == "static" or t < APPROACH_S:
            return p0_w
        ph = 2.0 * math.pi * (t - APPROACH_S) / period_s
        return p0_w + radius_m * np.array([math.cos(ph) - 1.0, math.sin(ph), 0.0])

    pose = {"p": sim.hold.copy(), "R": np.eye(3)}

    def to_base(p_w: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        # The slow arm cannot follow the airframe's sub-degree wobble; chasing it couples the two into an
        # oscillation (arm motion → COM moment → attitude → IK). Track the low-passed UAV pose instead.
        s = sim.world.quad.state
        k = 0.01 / POSE_FILTER_S
        pose["p"] = pose["p"] + k * (s.position_m - pose["p"])
        u, _, vt = np.linalg.svd(pose["R"] + k * (s.attitude - pose["R"]))
        pose["R"] = u @ vt
        p_v = pose["R"].T @ (p_w - pose["p"])
        out: np.ndarray[Any, Any] = np.linalg.solve(T_VB, np.append(p_v, 1.0))[:3]
        return out

    def arm_setpoint(t: float) -> None:
        nonlocal correction
        goal_B = to_base(target_world(t))
        if tip_loop and t > 1.0:
            est = model.shape_from_motors(sim.arm.encoder_d_m() * 1e3)
            predicted = np.asarray(model.tip_pose(est))[:3, 3]
            correction = correction + TIP_LOOP_GAIN * 0.01 * (goal_B - predicted)
            correction = np.clip(correction, -0.05, 0.05)
        T = np.eye(4)
        T[:3, :3] = R_B
        T[:3, 3] = goal_B + correction
        res = tracker.step(T)
        if res.success or res.position_error_mm < 20.0:
            sim.arm.desired_shape = res.shape

    def tick(s: CoSim) -> None:
        tip = s.world.end_disks.position_m[2]
        rec.add(t=s.t, err=(tip - target_world(s.t)).tolist())

    sim.arm_setpoint, sim.on_tick = arm_setpoint, tick
    sim.arm_feed_forward = lambda t: measured_arm_feed_forward(sim)
    sim.run(seconds)
    return {"kind": kind, **rec.rows}


def summary(r: dict[str, Any], settle_s: float) -> dict[str, Any]:
    t = np.asarray(r["t"])
    n = np.linalg.norm(np.asarray(r["err"]), axis=1)
    sel = t >= settle_s
    if not sel.any():
        sel = t >= t[-1] / 2.0
    return {"rmse_m": rmse(n[sel]), "max_m": float(n[sel].max()), "window_s": [float(t[sel][0]), float(t[-1])]}


def plot(runs: list[dict[str, Any]]) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for a, r in zip(ax, runs, strict=True):
        e = np.asarray(r["err"]) * 1000
        for i, c in enumerate("xyz"):
            a.plot(r["t"], e[:, i], label=f"e_{c}")
        a.plot(r["t"], np.linalg.norm(e, axis=1), "k", label="|e|")
        a.set_ylabel(f"{r['kind']} tip error (mm)")
        a.set_ylim(-60, 60)
        a.legend(fontsize=7)
    ax[-1].set_xlabel("time (s)")
    fig.suptitle("Tip tracking through IK while hovering (co-simulation, truth tip)")
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/experiments"))
    ap.add_argument("--seconds", type=float, default=26.0, help="simulated seconds per run")
    ap.add_argument("--radius-m", type=float, default=0.05)
    ap.add_argument("--period-s", type=float, default=12.0)
    ap.add_argument("--no-tip-loop", action="store_true")
    ap.add_argument("--ik-mode", choices=("5d", "6d"), default="5d",
                    help="5d: position + tool axis (the default; 6d also pins the roll about the axis)")
    args = ap.parse_args(argv)
    loop = not args.no_tip_loop
    with ProcessPoolExecutor(2) as pool:
        futs = [pool.submit(run, k, args.seconds, args.radius_m, args.period_s, loop, args.ik_mode)
                for k in ("static", "moving")]
        runs = [f.result() for f in futs]
    static = summary(runs[0], APPROACH_S + 6.0)
    moving = summary(runs[1], APPROACH_S + 2.0)
    metrics = {
        "static": static,
        "moving": moving,
        "moving_target": {"circle_radius_m": args.radius_m, "period_s": args.period_s},
        "tip_loop": loop,
        "ik": f"ArmModel.ik_tracker('{args.ik_mode}'), warm-started, 100 Hz, target in the low-passed UAV frame",
        "tip_truth": "World.end_disks.position_m[2] (tool offset 0)",
        "goals_m": {"static": STATIC_GOAL_M, "moving": MOVING_GOAL_M},
    }
    ok = static["max_m"] <= STATIC_GOAL_M and moving["max_m"] <= MOVING_GOAL_M
    return finish("tip_tracking", args.out, metrics, plot(runs), ok)


if __name__ == "__main__":
    raise SystemExit(main())
