"""Failsafe thresholds and logging. Failure is data: these only say when the mode machine must act and how."""

from __future__ import annotations

import enum
from typing import Any

from pydantic import Field, model_validator

from aet_rt.config.base import ConfigModel, over_defaults


class FailsafeAction(enum.StrEnum):
    REPORT = "report"  # count and show, change nothing
    HOLD = "hold"  # arm holds its last set-point
    RELAX = "relax"  # arm goes to the low-tension floor
    HOVER = "hover"  # UAV holds position, arm holds
    LAND = "land"


class CountInWindow(ConfigModel):
    count: int = Field(ge=1, le=10000)
    window: int = Field(ge=1, le=100000, description="in cycles of the loop that sees the event")
    action: FailsafeAction

    @model_validator(mode="after")
    def _count_fits(self) -> CountInWindow:
        if self.count > self.window:
            raise ValueError("count cannot exceed window")
        return self


class Timeout(ConfigModel):
    after_s: float = Field(gt=0.0, le=60.0)
    action: FailsafeAction


class CommandValidation(ConfigModel):
    max_age_s: float = Field(default=0.5, gt=0.0, le=10.0, description="older set-points are refused")
    max_bending_rate_rad_s: float = Field(default=1.6, gt=0.0, le=10.0, description="end-disk rate seen in the paper")
    max_position_step_m: float = Field(default=0.5, gt=0.0, le=10.0)
    refuse_non_finite: bool = True


class FailsafesConfig(ConfigModel):
    @model_validator(mode="before")
    @classmethod
    def _partial_sections(cls, data: Any) -> Any:
        return over_defaults(cls, data)

    servo_missing_replies: CountInWindow = CountInWindow(count=5, window=50, action=FailsafeAction.HOLD)
    servo_overload: CountInWindow = CountInWindow(count=3, window=10, action=FailsafeAction.RELAX)
    imu_stale: Timeout = Timeout(after_s=0.1, action=FailsafeAction.HOLD)
    odometry_loss: Timeout = Timeout(after_s=0.3, action=FailsafeAction.HOVER)
    heartbeat_loss: Timeout = Timeout(after_s=2.0, action=FailsafeAction.LAND)
    task_overruns: CountInWindow = CountInWindow(count=20, window=1000, action=FailsafeAction.REPORT)
    command: CommandValidation = CommandValidation()


class LogLevel(enum.StrEnum):
    DEBUG = "DEBUG"
    INFO = "INFO"
    WARNING = "WARNING"
    ERROR = "ERROR"


class StatusDetail(enum.StrEnum):
    BRIEF = "brief"  # the line a person reads (aet_rt/app/status.py)
    VERBOSE = "verbose"  # that line and the scheduler table under it (what tools parse); aet-run --verbose


class LoggingConfig(ConfigModel):
    level: LogLevel = LogLevel.INFO
    file: str | None = Field(default=None, description="the event/status log (aet-run --log overrides; none: stdout)")
    status_period_s: float = Field(default=1.0, ge=0.05, le=3600.0)
    status: StatusDetail = Field(default=StatusDetail.BRIEF, description="brief: the status line; verbose: and the "
                                 "scheduler table under it")
    fsync_period_s: float | None = Field(default=0.1, ge=0.0, le=60.0,
                                         description="fsync a log file at most this often; 0: every write; null: never")
    queue_lines: int = Field(default=10000, ge=16, le=1_000_000, description="lines queued for the writer; more drop")
    follow_symlinks: bool = Field(default=False, description="open a log file path that is a symlink")
