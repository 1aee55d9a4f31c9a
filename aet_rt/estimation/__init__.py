"""State estimation: pure numpy filters, no event loop (each is wrapped as a scheduler task elsewhere).

* :class:`AttitudeEkf` — 1 kHz quaternion + gyro-bias EKF of the UAV (accelerometer / magnetometer / yaw updates,
  Mahalanobis gating, health); :class:`FilterpyAttitudeEkf` runs the same model on filterpy, selectable in the
  runtime (:func:`~aet_rt.estimation.attitude_filter.attitude_filter`) and the form the tests check it against.
* :class:`VelocityKf` — world-frame velocity/position from acceleration and delayed LiDAR-inertial odometry.
* :class:`EndDiskFilter` — per end disk, gravity direction from the WitMotion IMU and the shape model.
"""

from typing import TYPE_CHECKING

from aet_rt.estimation.attitude import (
    CHI2_999,
    AttitudeEkf,
    AttitudeEkfConfig,
    EkfHealth,
    EkfStats,
)
from aet_rt.estimation.end_disk import EndDiskFilter, EndDiskFilterConfig, EndDiskStats
from aet_rt.estimation.errors import EstimationError, EstimatorInputError, EstimatorTimeError
from aet_rt.estimation.velocity import (
    VelocityKf,
    VelocityKfConfig,
    VelocityKfHealth,
    VelocityKfStats,
    world_acceleration,
    world_acceleration_q,
)

if TYPE_CHECKING:
    from aet_rt.estimation.attitude_reference import FilterpyAttitudeEkf


def __getattr__(name: str) -> object:
    # filterpy imports scipy.stats (seconds of start-up): imported only where the filterpy form is asked for
    if name == "FilterpyAttitudeEkf":
        from aet_rt.estimation.attitude_reference import FilterpyAttitudeEkf

        return FilterpyAttitudeEkf
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CHI2_999",
    "AttitudeEkf",
    "AttitudeEkfConfig",
    "EkfHealth",
    "EkfStats",
    "EndDiskFilter",
    "EndDiskFilterConfig",
    "EndDiskStats",
    "EstimationError",
    "EstimatorInputError",
    "EstimatorTimeError",
    "FilterpyAttitudeEkf",
    "VelocityKf",
    "VelocityKfConfig",
    "VelocityKfHealth",
    "VelocityKfStats",
    "world_acceleration",
    "world_acceleration_q",
]
