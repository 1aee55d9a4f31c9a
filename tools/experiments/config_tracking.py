"""Paper experiment (Fig. 7a): the configuration controller tracking section swings, next to the authors' log.

Our cascade (ConfigurationController → TensionLoop → SpeedLoop on the World's reel servos) is driven with THE
AUTHORS' desired α profile (file 14); their own estimate and error columns
are reported beside ours. Our α is read two ways: the runtime's estimate (shape_from_motors of the encoders) and
the World's truth. By default the airframe is held still (World.bench: the arm's tracking hardly depends on the
UAV's sub-degree hover motion and the airframe step is most of the cost); ``--in-flight`` hovers it instead.

The log holds no direction angles β. All sections in one plane, bent the same way (β = 0, 0, 0), is the one
planar choice in which the log's bends do not fit the reels: it needs 73 mm on motor 3 for ~18 s where the
travel limit is 60 mm (the authors' max-bending log reaches 58 mm) — yet the authors' arm flew those bends. The
default is therefore the planar S-shape β = (0, 180°, 0), in which the log fits (≤ 55 mm); ``--beta-deg 0,0,0``
runs the other (the configuration controller then shrinks section 2's bend to the travel for those 18 s).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from aet_rt.config import AetConfig, load_config
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from tools.experiments.cosim import (
    AUTHORS,
    DEFAULT_CONFIG,
    CoSim,
    Recorder,
    finish,
    measured_arm_feed_forward,
    pyplot,
    rmse,
)

LOG = AUTHORS / "14-Figure7a-manipulator_config_controller.csv"
MAX_LAG_S = 3.0
DEFAULT_BETA_DEG = (0.0, 180.0, 0.0)


def load_log(path: Path = LOG) -> dict[str, np.ndarray[Any, Any]]:
    d = np.genfromtxt(path, delimiter=",", skip_header=1)
    return {"t": d[:, 0], "est": d[:, [1, 3, 5]], "des": d[:, [2, 4, 6]], "err": d[:, 7:10]}


def lag_s(t: np.ndarray[Any, Any], des: np.ndarray[Any, Any], est: np.ndarray[Any, Any]) -> float:
    """Delay τ ∈ [0, MAX_LAG_S] minimising the RMS of est(t) − des(t − τ) (uniform 0.01 s grid)."""
    grid = np.arange(t[0], t[-1], 0.01)
    d, e = np.interp(grid, t, des), np.interp(grid, t, est)
    best, best_k = math.inf, 0
    for k in range(min(int(MAX_LAG_S / 0.01), len(grid) // 2) + 1):
        r = float(np.mean((e[k:] - d[: len(d) - k]) ** 2))
        if r < best:
            best, best_k = r, k
    return best_k * 0.01


def stats(t: np.ndarray[Any, Any], des: np.ndarray[Any, Any], est: np.ndarray[Any, Any]) -> list[dict[str, float]]:
    out = []
    for i in range(3):
        err = est[:, i] - des[:, i]
        out.append({"rmse_deg": rmse(err), "max_abs_deg": float(np.abs(err).max()),
                    "lag_s": lag_s(t, des[:, i], est[:, i])})
    return out


def with_speed_limit(speed_mm_s: float | None, travel_mm: float | None = None) -> AetConfig:
    """The sim config, optionally with another reel speed limit (the authors' flight log moves up to ~17 mm/s)
    and another reel travel limit (diagnostic)."""
    cfg = load_config(DEFAULT_CONFIG)
    if speed_mm_s is not None:
        arm = cfg.control.arm.model_copy(update={"motor_speed_limit_mm_s": speed_mm_s})
        cfg = cfg.model_copy(update={"control": cfg.control.model_copy(update={"arm": arm})})
    if travel_mm is not None:
        motors = cfg.vehicle.motors.model_copy(update={"travel_limit_mm": travel_mm})
        cfg = cfg.model_copy(update={"vehicle": cfg.vehicle.model_copy(update={"motors": motors})})
    return cfg


def run(log: dict[str, np.ndarray[Any, Any]], seconds: float, in_flight: bool, speed_mm_s: float | None = None,
        travel_mm: float | None = None, beta_deg: tuple[float, ...] = DEFAULT_BETA_DEG) -> dict[str, Any]:
    sim = CoSim(with_speed_limit(speed_mm_s, travel_mm), torque_ff=True)
    sim.world.bench = not in_flight
    model = sim.world.model
    des_rad = np.radians(log["des"])
    beta = np.radians(beta_deg)
    rec = Recorder()

    def arm_setpoint(t: float) -> None:
        alpha = np.array([np.interp(t, log["t"], des_rad[:, i]) for i in range(3)])
        sim.arm.desired_shape = planar_shape(alpha, beta)

    def tick(s: CoSim) -> None:
        est = model.shape_from_motors(s.arm.encoder_d_m() * 1e3).w
        limited, _ = s.arm.configuration.limit_shape(s.arm.desired_shape)
        rec.add(t=s.t, travel_limited=s.arm.configuration.limit_travel(limited)[1],
                est=np.degrees(np.hypot(est[:, 0], est[:, 1])).tolist(),
                truth=np.degrees(np.hypot(s.world.shape.w[:, 0], s.world.shape.w[:, 1])).tolist(),
                des=[float(np.interp(s.t, log["t"], log["des"][:, i])) for i in range(3)])

    sim.arm_setpoint, sim.on_tick = arm_setpoint, tick
    sim.arm_feed_forward = lambda t: measured_arm_feed_forward(sim)
    sim.run(seconds)
    return rec.rows


def planar_shape(alpha: np.ndarray[Any, Any], beta: np.ndarray[Any, Any]) -> ArmConfiguration:
    """w = (−α cos β, α sin β) per section (β = 0 as planning.section_swing), (..., 3) → (..., 3, 2)."""
    return ArmConfiguration(np.stack([-alpha * np.cos(beta), alpha * np.sin(beta)], axis=-1))


def travel_needed(cfg: AetConfig, log: dict[str, np.ndarray[Any, Any]], seconds: float,
                  beta_deg: tuple[float, ...]) -> dict[str, Any]:
    """The reel travel the log's bends need under our calibrated map with directions β (desired clipped to the α
    limits, and the authors' own in-flight estimate), and for how long it exceeds the configured travel limit."""
    model = ArmModel.from_config(cfg)
    amax = np.degrees([s.alpha_max_rad for s in cfg.vehicle.arm.sections])
    sel = log["t"] <= seconds
    out: dict[str, Any] = {"beta_deg": list(beta_deg)}
    for key in ("des", "est"):
        shape = planar_shape(np.radians(np.minimum(log[key][sel], amax)), np.radians(beta_deg))
        d = np.abs(model.motors_from_shape(shape))
        over = (d > cfg.vehicle.motors.travel_limit_mm).any(axis=1)
        name = "desired" if key == "des" else "authors_estimate"
        out[name] = {"max_abs_d_mm": d.max(axis=0).round(2).tolist(),
                     "seconds_beyond_limit": float(over.sum() * np.median(np.diff(log["t"])))}
    return out


def plot(log: dict[str, Any], ours: dict[str, Any]) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    t = np.asarray(ours["t"])
    sel = log["t"] <= t[-1]
    for i in range(3):
        a = ax[i]
        a.plot(log["t"][sel], log["des"][sel, i], "k--", lw=1, label="desired (authors')")
        a.plot(log["t"][sel], log["est"][sel, i], color="tab:red", lw=1, label="authors' in flight")
        a.plot(t, np.asarray(ours["est"])[:, i], color="tab:blue", lw=1, label="ours (estimate)")
        a.plot(t, np.asarray(ours["truth"])[:, i], color="tab:cyan", lw=0.8, ls=":", label="ours (truth)")
        a.set_ylabel(f"section {i + 1} α (deg)")
        a.legend(fontsize=7, loc="upper right")
    ax[-1].set_xlabel("time (s)")
    fig.suptitle("Configuration controller: authors' desired profile, their tracking vs ours (co-simulation)")
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/experiments"))
    ap.add_argument("--seconds", type=float, default=None, help="simulated seconds (default: the whole log)")
    ap.add_argument("--in-flight", action="store_true", help="hover the airframe instead of holding it")
    ap.add_argument("--speed-limit-mm-s", type=float, default=None, help="override the reel speed limit")
    ap.add_argument("--travel-limit-mm", type=float, default=None, help="diagnostic: override the reel travel limit")
    ap.add_argument("--beta-deg", default=",".join(f"{b:g}" for b in DEFAULT_BETA_DEG),
                    help="the sections' direction angles β1,β2,β3 (deg; the log has none)")
    args = ap.parse_args(argv)
    beta_deg = tuple(float(x) for x in args.beta_deg.split(","))
    if len(beta_deg) != 3:
        ap.error("--beta-deg takes three comma-separated angles")
    cfg = with_speed_limit(args.speed_limit_mm_s, args.travel_limit_mm)
    log = load_log()
    seconds = float(log["t"][-1]) if args.seconds is None else min(args.seconds, float(log["t"][-1]))
    ours = run(log, seconds, args.in_flight, args.speed_limit_mm_s, args.travel_limit_mm, beta_deg)
    t = np.asarray(ours["t"])
    sel = log["t"] <= t[-1]
    theirs = stats(log["t"][sel], log["des"][sel], log["est"][sel])
    ours_est = stats(t, np.asarray(ours["des"]), np.asarray(ours["est"]))
    ours_truth = stats(t, np.asarray(ours["des"]), np.asarray(ours["truth"]))
    free = ~np.asarray(ours["travel_limited"], dtype=bool)
    err_free = (np.asarray(ours["truth"]) - np.asarray(ours["des"]))[free]
    metrics = {
        "log": LOG.name,
        "simulated_s": float(t[-1]),
        "airframe": "hovering" if args.in_flight else "held still (World.bench)",
        "direction_beta_deg": list(beta_deg),
        "reel_speed_limit_mm_s": cfg.control.arm.motor_speed_limit_mm_s,
        "reel_travel_limit_mm": cfg.vehicle.motors.travel_limit_mm,
        "travel_needed": travel_needed(cfg, log, seconds, beta_deg),
        "travel_needed_all_beta_0": travel_needed(cfg, log, seconds, (0.0, 0.0, 0.0))["desired"],
        "authors": {f"section_{i + 1}": theirs[i] for i in range(3)},
        "ours_estimate": {f"section_{i + 1}": ours_est[i] for i in range(3)},
        "ours_truth": {f"section_{i + 1}": ours_truth[i] for i in range(3)},
        "travel_limited_s": float((~free).sum() * 0.01),
        "ours_truth_rmse_deg_outside_travel_limited": [rmse(err_free[:, i]) for i in range(3)],
        "note": "err = est − des; desired beyond a section's bending limit is clipped by our configuration "
        "controller (section 3 limit 132°, the log asks up to 137.5°); where a motor pair would overrun the reel "
        "travel limit the controller shrinks that section's own bend (travel_limited_s). The log has no β: "
        "with all β = 0 its bends need more than the configured travel (travel_needed_all_beta_0), so the "
        "default plane is the S-shape β = (0, 180, 0) in which they fit",
        "goal": "our RMSE per section no worse than the authors'",
    }
    ok = all(ours_truth[i]["rmse_deg"] <= theirs[i]["rmse_deg"] for i in range(3))
    return finish("config_tracking", args.out, metrics, plot(log, ours), ok)


if __name__ == "__main__":
    raise SystemExit(main())
