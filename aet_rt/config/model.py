"""The root configuration model: one file (possibly ``extends:``-ing another) → one :class:`AetConfig`.

Constructing an :class:`AetConfig` runs the cross-field checks and the bus-budget check; a config that fails them
raises :class:`ConfigError` listing every problem (pydantic lets non-``ValueError`` exceptions through).
"""

from __future__ import annotations

from pydantic import model_validator

from aet_rt.config.access import PortAccessConfig
from aet_rt.config.base import ConfigModel
from aet_rt.config.budget import budget_report
from aet_rt.config.checks import cross_field_issues
from aet_rt.config.control import ControlConfig
from aet_rt.config.devices import DevicesConfig
from aet_rt.config.errors import ConfigError
from aet_rt.config.estimation import EstimationConfig
from aet_rt.config.failsafes import FailsafesConfig, LoggingConfig
from aet_rt.config.loops import LoopsConfig
from aet_rt.config.recording import RecordingConfig
from aet_rt.config.sim import HilConfig, SimConfig
from aet_rt.config.supervisor import SupervisorConfig
from aet_rt.config.vehicle import VehicleConfig


class AetConfig(ConfigModel):
    vehicle: VehicleConfig
    devices: DevicesConfig | None = None  # None: a vehicle-only file (geometry, limits, calibration)
    loops: LoopsConfig = LoopsConfig()
    control: ControlConfig = ControlConfig()
    estimation: EstimationConfig = EstimationConfig()
    failsafes: FailsafesConfig = FailsafesConfig()
    supervisor: SupervisorConfig = SupervisorConfig()
    logging: LoggingConfig = LoggingConfig()
    recording: RecordingConfig = RecordingConfig()
    operator: PortAccessConfig | None = None  # None: no operator interface unless aet-run is asked for one
    sim: SimConfig | None = None
    hil: HilConfig | None = None

    @model_validator(mode="after")
    def _whole_config(self) -> AetConfig:
        issues = cross_field_issues(self) + budget_report(self).issues()
        if issues:
            raise ConfigError(issues)
        return self
