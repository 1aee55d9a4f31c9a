"""Vehicle geometry, limits, masses and the arm calibration block (``configs/vehicle.yaml``).

Placeholder of the skeleton; the kinematics work fills it in.
"""

from __future__ import annotations

from aet_rt.config.base import ConfigModel


class VehicleConfig(ConfigModel):
    name: str = "aet"
