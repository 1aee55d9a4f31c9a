"""Paper experiment: the UAV hovers while each arm section in turn swings through its range.

Reports the UAV's attitude deviation (paper ±5°; our goal ±2°) without and with the arm feed-forward (the
predicted COM acceleration into the thrust vector and the COM gravity moment as a body-torque feed-forward, from
planning.predicted_arm_motion along the planned swing). The two runs go in parallel processes.
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from aet_rt.control.uav import ArmFeedForward
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.planning.arm_trajectory import MotorTrajectory, section_swing
from aet_rt.planning.whole_body import predicted_arm_motion
from tools.experiments.cosim import CoSim, Recorder, finish, pyplot, rmse, roll_pitch_deg

GOAL_DEG = 2.0
PAPER_DEG = 5.0
SETTLE_S = 1.0


class SwingPlan:
    """The sections' swings one after another, sampled as shapes on the 100 Hz grid."""

    def __init__(self, model: ArmModel, amplitude_deg: float, cycles: int, beta_deg: float = 0.0) -> None:
        self.pieces: list[tuple[float, MotorTrajectory]] = []
        t0 = SETTLE_S
        for sec in range(3):
            amp = min(math.radians(amplitude_deg), float(model.geometry.alpha_max_rad[sec]))
            traj = section_swing(model, sec, amp, beta_rad=math.radians(beta_deg), cycles=cycles, one_sided=True,
                                 dwell_s=0.3)
            self.pieces.append((t0, traj))
            t0 += traj.duration + 0.5
        self.duration = t0 + SETTLE_S
        self.times = np.arange(0.0, self.duration + 0.02, 0.01)
        self.shapes = np.stack([self._shape(model, t) for t in self.times])
        self.motion = predicted_arm_motion(model, self.times, self.shapes)

    def _shape(self, model: ArmModel, t: float) -> np.ndarray[Any, Any]:
        for t0, traj in self.pieces:
            if t0 <= t <= t0 + traj.duration:
                return np.asarray(traj.shapes(model, t - t0).w).reshape(3, 2)
        return np.zeros((3, 2))

    def index(self, t: float) -> int:
        return min(len(self.times) - 1, max(0, round(t / 0.01)))


def run(feed_forward: bool, amplitude_deg: float, cycles: int, seconds: float | None,
        beta_deg: float = 0.0) -> dict[str, Any]:
    sim = CoSim(torque_ff=feed_forward)
    plan = SwingPlan(sim.world.model, amplitude_deg, cycles, beta_deg)
    rec = Recorder()

    def arm_setpoint(t: float) -> None:
        sim.arm.desired_shape = ArmConfiguration(plan.shapes[plan.index(t)])

    def ff(t: float) -> ArmFeedForward | None:
        return plan.motion.feed_forward(plan.index(t)) if feed_forward else None

    def tick(s: CoSim) -> None:
        st = s.world.quad.state
        roll, pitch = roll_pitch_deg(st.attitude)
        alpha = np.degrees(np.hypot(s.world.shape.w[:, 0], s.world.shape.w[:, 1]))
        rec.add(t=s.t, roll=roll, pitch=pitch, pos=(st.position_m - s.hold).tolist(), alpha=alpha.tolist())

    sim.arm_setpoint, sim.arm_feed_forward, sim.on_tick = arm_setpoint, ff, tick
    sim.run(plan.duration if seconds is None else min(seconds, plan.duration))
    return {"feed_forward": feed_forward, **rec.rows}


def summary(r: dict[str, Any]) -> dict[str, float]:
    roll, pitch = np.asarray(r["roll"]), np.asarray(r["pitch"])
    pos = np.asarray(r["pos"])
    return {
        "max_abs_roll_deg": float(np.abs(roll).max()),
        "max_abs_pitch_deg": float(np.abs(pitch).max()),
        "max_tilt_deviation_deg": float(max(np.abs(roll).max(), np.abs(pitch).max())),
        "rms_pitch_deg": rmse(pitch),
        "rms_roll_deg": rmse(roll),
        "max_position_deviation_m": float(np.linalg.norm(pos, axis=1).max()),
        "rms_position_deviation_m": rmse(np.linalg.norm(pos, axis=1)),
    }


def plot(runs: list[dict[str, Any]]) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for r in runs:
        label = "with arm feed-forward" if r["feed_forward"] else "no feed-forward"
        ax[0].plot(r["t"], r["pitch"], label=f"pitch, {label}")
        ax[0].plot(r["t"], r["roll"], ls="--", label=f"roll, {label}")
        pos = np.asarray(r["pos"]) * 100
        ax[1].plot(r["t"], pos[:, 0], label=f"x, {label}")
        ax[1].plot(r["t"], pos[:, 1], ls="--", label=f"y, {label}")
    for y in (GOAL_DEG, -GOAL_DEG):
        ax[0].axhline(y, color="g", lw=0.8, ls=":")
    for y in (PAPER_DEG, -PAPER_DEG):
        ax[0].axhline(y, color="r", lw=0.8, ls=":")
    ax[0].set_ylabel("UAV attitude (deg)")
    ax[0].legend(fontsize=7)
    ax[1].set_ylabel("position deviation (cm)")
    ax[1].legend(fontsize=7)
    alpha = np.asarray(runs[0]["alpha"])
    for i in range(3):
        ax[2].plot(runs[0]["t"], alpha[:, i], label=f"section {i + 1} α")
    ax[2].set_ylabel("bending α (deg)")
    ax[2].set_xlabel("time (s)")
    ax[2].legend(fontsize=7)
    fig.suptitle("Hovering while the arm swings (co-simulation)")
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/experiments"))
    ap.add_argument("--seconds", type=float, default=None, help="cap the simulated duration (smoke tests)")
    ap.add_argument("--amplitude-deg", type=float, default=60.0, help="stroke of each section (capped at its limit)")
    ap.add_argument("--cycles", type=int, default=1)
    ap.add_argument("--beta-deg", type=float, default=0.0, help="swing plane (0: the arm loads the roll axis)")
    args = ap.parse_args(argv)
    with ProcessPoolExecutor(2) as pool:
        futs = [pool.submit(run, ff, args.amplitude_deg, args.cycles, args.seconds, args.beta_deg)
                for ff in (False, True)]
        runs = [f.result() for f in futs]
    without, with_ff = (summary(r) for r in runs)
    metrics = {
        "amplitude_deg": args.amplitude_deg,
        "cycles": args.cycles,
        "beta_deg": args.beta_deg,
        "simulated_s": float(runs[0]["t"][-1]),
        "without_feed_forward": without,
        "with_feed_forward": with_ff,
        "feed_forward": "COM acceleration into the thrust vector + COM gravity moment as body-torque feed-forward "
        "added by the board's rate loop (a board that accepts one); from predicted_arm_motion of the plan",
        "state_feedback": "simulator truth (no EKF)",
        "goal_deg": GOAL_DEG,
        "paper_deg": PAPER_DEG,
    }
    ok = with_ff["max_tilt_deviation_deg"] <= GOAL_DEG
    return finish("hover_arm_swing", args.out, metrics, plot(runs), ok)


if __name__ == "__main__":
    raise SystemExit(main())
