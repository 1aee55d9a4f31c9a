"""Paper experiment (Fig. 5c): the arm's centre-of-mass moment estimate against the simulator's truth.

The arm is driven (through the cascade) with the α profile of the authors' COM simulation (file 10, β = 0). At
100 Hz two estimates are compared with the World's own moment (its arm load: the physical shape's COM, with
dynamics, gravity sag and backlash): ArmModel.com_moment of the shape the encoders map to (the reels' shape: it
leads the physical arm by the arm's response), and of the shape :class:`ArmResponseModel` (the arm's response,
identified from the simulator by tools/experiments/arm_response_id.py) predicts from the same encoders. The
authors' chord-midpoint COM model is evaluated on the encoder shape for comparison.

Metric: the error vector's largest component, max over the whole run (per axis, world axes, kg·cm) — the goal
(±0.05 kg·cm) and the paper's band (±0.1 kg·cm) bound it; the RMS of the error vector's norm is reported too.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from aet_rt.control.arm_response import SIM_ARM_RESPONSE, ArmResponse, ArmResponseModel
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.sim.quadrotor import GRAVITY
from tools.experiments.cosim import AUTHORS, CoSim, Recorder, finish, measured_arm_feed_forward, pyplot, rmse

LOG = AUTHORS / "10-Figure5c-arm_com_simulation.csv"
NM_PER_KGCM = 0.0980665
GOAL_KGCM = 0.05
PAPER_KGCM = 0.1
SETTLE_S = 1.0


def chord_midpoint_com_b(model: ArmModel, shape: ArmConfiguration) -> np.ndarray[Any, Any]:
    """The paper's COM model: each section's mass at the midpoint of its two end-disk centres (+ point masses)."""
    g = model.geometry
    poses = np.asarray(model.disk_poses(shape))
    disks = poses[:, :3, 3]
    prev = np.vstack([np.zeros(3), disks[:2]])
    tip = disks[2] + poses[2, :3, :3] @ g.tool_m
    moment = g.section_mass_kg @ (0.5 * (prev + disks)) + g.disk_mass_kg @ disks + g.tool_mass_kg * tip
    out: np.ndarray[Any, Any] = moment / model.mass_kg
    return out


def moment_world(model: ArmModel, com_b: np.ndarray[Any, Any], R_IV: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    c_v = model.T_VB[:3, :3] @ com_b + model.T_VB[:3, 3]
    out: np.ndarray[Any, Any] = np.cross(R_IV @ c_v, np.array([0.0, 0.0, -GRAVITY * model.mass_kg]))
    return out


def run(seconds: float, in_flight: bool, ideal_arm: bool = False,
        response: ArmResponse = SIM_ARM_RESPONSE) -> dict[str, Any]:
    d = np.genfromtxt(LOG, delimiter=",", skip_header=1)
    t_log, alpha = d[:, 0] + SETTLE_S, np.radians(d[:, [1, 3, 5]])
    beta = np.radians(d[:, [2, 4, 6]])
    sim = CoSim(torque_ff=True)
    sim.world.bench = not in_flight
    if ideal_arm:  # diagnostic: which part of the error do backlash and gravity sag make?
        sim.world.arm.params = replace(sim.world.arm.params, backlash_m=(0.0,) * 6, gravity_sag_rad_per_g=0.0)
    model = sim.world.model
    response_model = ArmResponseModel(lambda d: model.shape_from_motors(d * 1e3), response)
    R_VB = model.T_VB[:3, :3]
    rec = Recorder()

    def arm_setpoint(t: float) -> None:
        a = np.array([np.interp(t, t_log, alpha[:, i]) for i in range(3)])
        b = np.array([np.interp(t, t_log, beta[:, i]) for i in range(3)])
        sim.arm.desired_shape = ArmConfiguration(np.column_stack([-a * np.cos(b), a * np.sin(b)]))

    def tick(s: CoSim) -> None:
        R = s.world.quad.state.attitude
        d = s.arm.encoder_d_m()
        est = model.shape_from_motors(d * 1e3)
        tau_est = np.asarray(model.com_moment(est, R))
        g_base = (R @ R_VB).T @ np.array([0.0, 0.0, -1.0])
        tau_resp = np.asarray(model.com_moment(response_model.update(d, 0.01, g_base), R))
        com_true_v = s.world.arm_load.com_m
        tau_true = np.cross(R @ com_true_v, np.array([0.0, 0.0, -GRAVITY * model.mass_kg]))
        tau_chord = moment_world(model, chord_midpoint_com_b(model, est), R)
        rec.add(t=s.t, est=(tau_est / NM_PER_KGCM).tolist(), resp=(tau_resp / NM_PER_KGCM).tolist(),
                true=(tau_true / NM_PER_KGCM).tolist(),
                chord=(tau_chord / NM_PER_KGCM).tolist())

    sim.arm_setpoint, sim.on_tick = arm_setpoint, tick
    sim.arm_feed_forward = lambda t: measured_arm_feed_forward(sim)
    sim.run(seconds)
    return rec.rows


def errors(est: np.ndarray[Any, Any], true: np.ndarray[Any, Any]) -> dict[str, float]:
    e = est - true
    return {"max_abs_kgcm": float(np.abs(e).max()), "rms_kgcm": rmse(np.linalg.norm(e, axis=1)),
            "p99_abs_kgcm": float(np.percentile(np.abs(e).max(axis=1), 99))}


def plot(r: dict[str, Any]) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    t = np.asarray(r["t"])
    est, resp, true, chord = (np.asarray(r[k]) for k in ("est", "resp", "true", "chord"))
    k = int(np.argmax(np.abs(true).max(axis=0)))  # the axis the planar motion loads
    ax[0].plot(t, true[:, k], "k", lw=1.2, label="simulator truth")
    ax[0].plot(t, est[:, k], "tab:blue", lw=1, label="encoder shape (arc centroid)")
    ax[0].plot(t, resp[:, k], "tab:green", lw=1, label="estimate: arm-response model (arc centroid)")
    ax[0].plot(t, chord[:, k], "tab:red", lw=0.8, ls="--", label="chord-midpoint model (authors')")
    ax[0].set_ylabel(f"COM moment τ_{'xyz'[k]} (kg·cm)")
    ax[0].legend(fontsize=7)
    ax[1].plot(t, est[:, k] - true[:, k], "tab:blue", lw=1, label="encoder shape − truth")
    ax[1].plot(t, resp[:, k] - true[:, k], "tab:green", lw=1, label="estimate (response model) − truth")
    ax[1].plot(t, chord[:, k] - true[:, k], "tab:red", lw=0.8, ls="--", label="chord model − truth")
    for y in (GOAL_KGCM, -GOAL_KGCM):
        ax[1].axhline(y, color="g", lw=0.8, ls=":")
    for y in (PAPER_KGCM, -PAPER_KGCM):
        ax[1].axhline(y, color="r", lw=0.8, ls=":")
    ax[1].set_ylabel("error (kg·cm)")
    ax[1].set_xlabel("time (s)")
    ax[1].legend(fontsize=7)
    fig.suptitle("Arm COM moment: estimate vs simulator truth (co-simulation)")
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/experiments"))
    ap.add_argument("--seconds", type=float, default=None, help="simulated seconds (default: the whole profile)")
    ap.add_argument("--in-flight", action="store_true", help="hover the airframe instead of holding it")
    ap.add_argument("--ideal-arm", action="store_true", help="diagnostic: the physics without backlash and sag")
    ap.add_argument("--response-hz", type=float, default=None,
                    help="sensitivity: the estimator's arm natural frequency instead of the identified one")
    args = ap.parse_args(argv)
    response = SIM_ARM_RESPONSE
    if args.response_hz is not None:
        response = replace(response, natural_frequency_hz=args.response_hz)
    full = float(np.genfromtxt(LOG, delimiter=",", skip_header=1)[-1, 0]) + 2.0 * SETTLE_S
    r = run(full if args.seconds is None else min(args.seconds, full), args.in_flight, args.ideal_arm, response)
    est, resp, true, chord = (np.asarray(r[k]) for k in ("est", "resp", "true", "chord"))
    metrics = {
        "profile": LOG.name,
        "simulated_s": float(r["t"][-1]),
        "airframe": "hovering" if args.in_flight else "held still (World.bench)",
        "arm_physics": "ideal (no backlash, no gravity sag): diagnostic" if args.ideal_arm else "as configured",
        "estimate_vs_truth": errors(resp, true),
        "encoder_shape_vs_truth": errors(est, true),
        "chord_midpoint_vs_truth": errors(chord, true),
        "truth_peak_kgcm": float(np.abs(true).max()),
        "goal_kgcm": GOAL_KGCM,
        "paper_kgcm": PAPER_KGCM,
        "estimate": "ArmModel.com_moment(ArmResponseModel(quantised encoder D)), world axes",
        "arm_response": {"natural_frequency_hz": response.natural_frequency_hz,
                         "damping_ratio": response.damping_ratio, "backlash_mm": response.backlash_m * 1e3,
                         "gravity_sag_rad_per_g": response.gravity_sag_rad_per_g},
        "metric": "max_abs_kgcm = largest |error component| over the whole run (the goal bounds it); "
        "rms_kgcm = RMS of the error vector's norm",
        "truth": "World.arm_load (COM of the physical shape: dynamics, gravity sag, backlash)",
    }
    ok = metrics["estimate_vs_truth"]["max_abs_kgcm"] <= GOAL_KGCM  # type: ignore[index]
    return finish("com_moment", args.out, metrics, plot(r), ok)


if __name__ == "__main__":
    raise SystemExit(main())
