"""Which implementation of the attitude EKF the runtime runs (the filters themselves take no YAML settings)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from aet_rt.config.base import ConfigModel

# The filterpy EKF's execution-time budget per run of the ekf task (µs): its measured predict + accelerometer update
# with margin for a loaded machine. It cannot share a 1 ms tick at 1 kHz, so selecting it means a slower ekf task
# whose budget is at least this (the CPU and busiest-tick checks then decide whether the table still fits).
FILTERPY_EKF_BUDGET_US = 600.0


class AttitudeEstimationConfig(ConfigModel):
    implementation: Literal["fast", "filterpy"] = Field(
        default="fast",
        description="fast: the hand-written numpy EKF (1 kHz); filterpy: the same model on filterpy's "
        f"ExtendedKalmanFilter, for cross-checking; needs loops.ekf.budget_us >= {FILTERPY_EKF_BUDGET_US:g}",
    )


class EstimationConfig(ConfigModel):
    attitude: AttitudeEstimationConfig = AttitudeEstimationConfig()
