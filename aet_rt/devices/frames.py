"""Frame conversions at the MAVLink edge, and only here.

MAVLink speaks NED for the world and FRD for the body. Inside aet-rt the world is ENU (x east, y north, z up)
and the body is FLU (x forward, y left, z up) — the ROS REP 103 convention MAVROS uses at the same edge, so a
quaternion (w, x, y, z) maps body FLU to world ENU. Both changes of axes are proper rotations by π, so every
conversion is its own inverse: the ``*_to_ned`` names exist for readable call sites.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

FloatArray = npt.NDArray[np.float64]
Vector = Sequence[float] | FloatArray

NED_TO_ENU: FloatArray = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""World axes: (east, north, up) = (y_NED, x_NED, −z_NED); symmetric and involutive."""
FRD_TO_FLU: FloatArray = np.diag([1.0, -1.0, -1.0])
"""Body axes: a rotation by π about the forward axis; involutive."""

_WORLD = Rotation.from_matrix(NED_TO_ENU)
_BODY = Rotation.from_matrix(FRD_TO_FLU)


def _vec3(v: Vector) -> FloatArray:
    array = np.asarray(v, dtype=np.float64)
    if array.shape != (3,):
        raise ValueError(f"expected a 3-vector, got shape {array.shape}")
    return array


def ned_to_enu(v: Vector) -> FloatArray:
    """A world position, velocity or acceleration from NED to ENU."""
    a = _vec3(v)
    return np.array([a[1], a[0], -a[2]])


enu_to_ned = ned_to_enu


def frd_to_flu(v: Vector) -> FloatArray:
    """A body vector (angular rate, specific force, body velocity) from FRD to FLU."""
    a = _vec3(v)
    return np.array([a[0], -a[1], -a[2]])


flu_to_frd = frd_to_flu


def _quat(q: Vector) -> FloatArray:
    array = np.asarray(q, dtype=np.float64)
    if array.shape != (4,):
        raise ValueError(f"expected a quaternion (w, x, y, z), got shape {array.shape}")
    norm = float(np.linalg.norm(array))
    if not math.isfinite(norm) or norm < 1e-6:
        raise ValueError(f"quaternion {array.tolist()} has no direction (norm {norm})")
    return array / norm


def _canonical(q: FloatArray) -> FloatArray:
    """The representative with w ≥ 0 (q and −q are the same rotation)."""
    return -q if q[0] < 0 else q


def quaternion_ned_frd_to_enu_flu(q_wxyz: Vector) -> FloatArray:
    """Attitude quaternion FRD→NED (MAVLink, w first) to FLU→ENU (aet-rt, w first), normalised, w ≥ 0."""
    q = _quat(q_wxyz)
    r = _WORLD * Rotation.from_quat([q[1], q[2], q[3], q[0]]) * _BODY
    x, y, z, w = r.as_quat()
    return _canonical(np.array([w, x, y, z]))


quaternion_enu_flu_to_ned_frd = quaternion_ned_frd_to_enu_flu


def euler_ned_to_quaternion_enu_flu(roll: float, pitch: float, yaw: float) -> FloatArray:
    """MAVLink ATTITUDE (ZYX Euler of FRD in NED, rad) as the FLU→ENU quaternion (w, x, y, z)."""
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    return quaternion_ned_frd_to_enu_flu([w, x, y, z])


def rotate(q_wxyz: Vector, v: Vector) -> FloatArray:
    """Rotate ``v`` by the quaternion (body vector → world vector for an attitude quaternion)."""
    q = _quat(q_wxyz)
    return np.asarray(Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply(_vec3(v)), dtype=np.float64)


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """Heading clockwise from north (NED) to counter-clockwise from east (ENU), wrapped to (−π, π]."""
    return _wrap(math.pi / 2 - yaw_ned)


yaw_enu_to_ned = yaw_ned_to_enu


def _wrap(angle: float) -> float:
    wrapped = math.remainder(angle, 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped
