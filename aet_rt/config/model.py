"""The root configuration model: one file (possibly ``extends:``-ing another) → one :class:`AetConfig`."""

from __future__ import annotations

from aet_rt.config.base import ConfigModel
from aet_rt.config.vehicle import VehicleConfig


class AetConfig(ConfigModel):
    vehicle: VehicleConfig
