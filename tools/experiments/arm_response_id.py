"""Identify the arm's response (encoder shape → physical shape) from the simulator, and check it on real data.

Simulator: the cascade drives the held airframe's arm through a multi-sine excitation of all three sections (not
the COM experiment's profile); at 100 Hz the encoders' D and the World's true configuration are recorded, and the
:class:`ArmResponse` parameters (natural frequency, damping, reel play) minimising the configuration error of
:class:`ArmResponseModel` are fitted by least squares.

Real arm (plausibility): in the authors' fast-move log (file 3, bench) section 1's bend from the motors (our
calibrated map) is compared with end disk 1's tilt from its IMU (angle between disk 1's gravity direction and
its rest direction), and the delay that best aligns them is reported next to the fitted model's delay 2ζ/ω_n.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from aet_rt.control.arm_response import ArmResponse, ArmResponseModel
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from tools.experiments.cosim import AUTHORS, CoSim

FAST_LOG = AUTHORS / "3-Figure4c-arm_max_move_speed.csv"
TICK_S = 0.01


def excitation(t: float) -> ArmConfiguration:
    """Three incommensurate sines per section, 0.1–0.9 Hz, up to ±60° (β varies too)."""
    w = np.zeros((3, 2))
    for i in range(3):
        f = np.array([0.11, 0.37, 0.83]) * (1.0 + 0.13 * i)
        a = 0.35 * np.sin(2 * np.pi * f[0] * t) + 0.45 * np.sin(2 * np.pi * f[1] * t + i) + 0.2 * np.sin(
            2 * np.pi * f[2] * t + 2 * i)
        w[i] = [-a, 0.3 * a * math.sin(0.2 * t + i)]
    return ArmConfiguration(w)


def record(seconds: float) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], ArmModel]:
    sim = CoSim()
    sim.world.bench = True
    d_rows: list[np.ndarray[Any, Any]] = []
    w_rows: list[np.ndarray[Any, Any]] = []

    def arm_setpoint(t: float) -> None:
        sim.arm.desired_shape = excitation(t)

    def tick(s: CoSim) -> None:
        d_rows.append(s.arm.encoder_d_m())
        w_rows.append(np.asarray(s.world.shape.w).reshape(6))

    sim.arm_setpoint, sim.on_tick = arm_setpoint, tick
    sim.run(seconds)
    return np.array(d_rows), np.array(w_rows), sim.world.model


def simulate(model: ArmModel, response: ArmResponse, d: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    m = ArmResponseModel(lambda x: model.shape_from_motors(x * 1e3), response)
    return np.array([np.asarray(m.update(row, TICK_S, np.array([0.0, 0.0, 1.0])).w).reshape(6) for row in d])


def fit(model: ArmModel, d: np.ndarray[Any, Any], w: np.ndarray[Any, Any]) -> dict[str, Any]:
    def residual(p: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        r = ArmResponse(natural_frequency_hz=p[0], damping_ratio=p[1], backlash_m=p[2] * 1e-3)
        out: np.ndarray[Any, Any] = (simulate(model, r, d) - w).ravel()
        return out

    sol = least_squares(residual, x0=[2.0, 1.0, 0.1], bounds=([0.3, 0.1, 0.0], [20.0, 3.0, 2.0]), x_scale=[1, 1, 0.1])
    raw = np.degrees(rmse_of(np.asarray(model.shape_from_motors(d * 1e3).w).reshape(-1, 6) - w))
    f, z, b = (float(v) for v in sol.x)
    return {"natural_frequency_hz": f, "damping_ratio": z, "backlash_mm": b,
            "config_rmse_deg_model": float(np.degrees(rmse_of(sol.fun))), "config_rmse_deg_encoder_shape": float(raw),
            "low_frequency_delay_s": 2.0 * z / (2.0 * math.pi * f)}


def rmse_of(x: np.ndarray[Any, Any]) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def gravity_direction(pitch_deg: np.ndarray[Any, Any], roll_deg: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    p, r = np.radians(pitch_deg), np.radians(roll_deg)
    return np.column_stack([-np.sin(p), np.sin(r) * np.cos(p), np.cos(r) * np.cos(p)])


def real_delay(model: ArmModel, window_s: tuple[float, float] = (3.0, 29.0)) -> dict[str, Any]:
    """Delay aligning section 1's motor-map bend with end disk 1's IMU tilt in the authors' fast-move log.

    Only the window where section 1 alone moves (the log re-zeroes its encoders at ~30 s); at each trial delay a
    gain and an offset are fitted too, because the map and the IMU tilt disagree in scale at large bends.
    """
    head = FAST_LOG.open().readline().strip().split(",")
    data = np.genfromtxt(FAST_LOG, delimiter=",", skip_header=1)
    col = {name.split(" ")[0]: k for k, name in enumerate(head)}
    t = data[:, 0]
    d_mm = data[:, [col[f"length_{j}"] for j in range(1, 7)]]
    alpha_motor = np.degrees(np.hypot(*np.asarray(model.shape_from_motors(d_mm).w)[:, 0].T))
    u = gravity_direction(data[:, col["end1_pitch"]], data[:, col["end1_roll"]])
    alpha_imu = np.degrees(np.arccos(np.clip(u @ u[0], -1.0, 1.0)))
    step = 0.005
    grid = np.arange(window_s[0], window_s[1], step)
    a_i = np.interp(grid, t, alpha_imu)
    coarse = np.arange(window_s[0], window_s[1], 0.5)  # the motor log updates in ~0.1 s stairs
    rates = np.diff(np.interp(coarse, t, alpha_motor)) / 0.5

    def fit_at(delay: float) -> tuple[float, float]:
        a_m = np.interp(grid - delay, t, alpha_motor)
        design = np.column_stack([a_m, np.ones_like(a_m)])
        coef, *_ = np.linalg.lstsq(design, a_i, rcond=None)
        return rmse_of(design @ coef - a_i), float(coef[0])

    delays = np.arange(-0.3, 0.3 + step / 2, step)  # negative: the IMU leads the logged motor readings
    scores = [fit_at(float(x)) for x in delays]
    k = int(np.argmin([sc[0] for sc in scores]))
    return {"log": FAST_LOG.name, "section": 1, "window_s": list(window_s), "best_delay_s": float(delays[k]),
            "rmse_deg_at_best_delay": scores[k][0], "rmse_deg_at_zero_delay": scores[len(delays) // 2][0],
            "imu_over_motor_gain": scores[k][1], "peak_rate_deg_s_over_0_5_s": float(np.abs(rates).max()),
            "motor_log_update_s": float(np.median(np.diff(t[np.flatnonzero(np.diff(d_mm[:, 0]))]))),
            "note": "best_delay_s = IMU tilt's delay behind the logged motor map (includes both sensors' latencies); "
            "the log's motor readings update in stairs, so a few tens of ms of arm lag cannot be resolved"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--out", type=Path, default=Path("out/experiments"))
    args = ap.parse_args(argv)
    d, w, model = record(args.seconds)
    out = {"experiment": "arm_response_id", "simulator_fit": fit(model, d, w), "real_arm_check": real_delay(model)}
    args.out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(out, indent=2)
    (args.out / "arm_response_id.json").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
