"""Cost of the arm feed-forward in the 100 Hz position task; prints one JSON object.

``update_us``: ArmFeedForwardLoop.update (ArmResponseModel step + three COM evaluations + the moment) per call;
``apply_us``: the attitude offset on the position loop's target; ``position_update_us``: UavPositionController.update
with the feed-forward, for scale. A swinging arm's D stream at 100 Hz; median and p99 over the calls.
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_HERE = _Path(__file__).resolve().parent
_sys.path[:] = [p for p in _sys.path if _Path(p or ".").resolve() != _HERE]
_sys.path.insert(0, str(_HERE.parents[1]))

import json
import math
import time

import numpy as np

from aet_rt.app.loops import uav_gains
from aet_rt.config import load_config
from aet_rt.control.arm_feed_forward import ArmFeedForwardLoop, BoardAttitudeModel
from aet_rt.control.arm_response import SIM_ARM_RESPONSE
from aet_rt.control.uav import HoverThrustEstimator, UavPositionController, UavReference
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration

N = 3000


def main() -> None:
    cfg = load_config(_HERE.parents[1] / "configs" / "sim.yaml")
    model = ArmModel.from_config(cfg)
    uav = cfg.control.uav
    loop = ArmFeedForwardLoop(model, SIM_ARM_RESPONSE, BoardAttitudeModel.from_gains(
        cfg.vehicle.uav.inertia_kg_m2, uav.board_attitude_p_per_s, uav.board_rate_p_per_s, uav.board_rate_i_per_s2))
    ctrl = UavPositionController(uav_gains(cfg), HoverThrustEstimator())
    sp = UavReference(np.array([0.0, 0.0, 1.5]), np.zeros(3), np.zeros(3))
    R = np.eye(3)
    ds = [model.motors_from_shape(ArmConfiguration.from_alpha_beta(
        np.array([0.6, 0.3, 0.0]) * 0.5 * (1 - math.cos(2 * math.pi * k / 300)), np.zeros(3))) * 1e-3
        for k in range(N)]
    upd, app, pos = [], [], []
    for k, d in enumerate(ds):
        t0 = time.perf_counter()
        ff = loop.update(d, R, k * 0.01)
        t1 = time.perf_counter()
        target = ctrl.update(np.array([0.0, 0.0, 1.5]), np.zeros(3), R, sp, 0.01, ff, cfg.vehicle.uav.mass_kg)
        t2 = time.perf_counter()
        loop.apply(target, ff, 0.01)
        t3 = time.perf_counter()
        upd.append(t1 - t0)
        pos.append(t2 - t1)
        app.append(t3 - t2)

    def stats(x: list[float]) -> dict[str, float]:
        a = np.asarray(x[100:]) * 1e6
        return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99))}

    print(json.dumps({"bench": "arm_feed_forward", "calls": N, "update_us": stats(upd), "apply_us": stats(app),
                      "position_update_us": stats(pos), "position_task_budget_us": cfg.loops.position.budget_us}))


if __name__ == "__main__":
    main()
