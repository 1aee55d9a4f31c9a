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

FloatArray = npt.NDArray[np.float64]
Vector = Sequence[float] | FloatArray

NED_TO_ENU: FloatArray = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""World axes: (east, north, up) = (y_NED, x_NED, −z_NED); symmetric and involutive."""
FRD_TO_FLU: FloatArray = np.diag([1.0, -1.0, -1.0])
"""Body axes: a rotation by π about the forward axis; involutive."""

_HALF_SQRT2 = math.sqrt(0.5)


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


def _quat(q: Vector) -> tuple[float, float, float, float]:
    if len(q) != 4:
        raise ValueError(f"expected a quaternion (w, x, y, z), got {len(q)} components")
    w, x, y, z = (float(c) for c in q)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm < 1e-6:
        raise ValueError(f"quaternion {[w, x, y, z]} has no direction (norm {norm})")
    return w / norm, x / norm, y / norm, z / norm


def quaternion_ned_frd_to_enu_flu(q_wxyz: Vector) -> FloatArray:
    """Attitude quaternion FRD→NED (MAVLink, w first) to FLU→ENU (aet-rt, w first), normalised, w ≥ 0.

    q_ENU = q_W ⊗ q ⊗ q_B with q_W = (0, √½, √½, 0) (NED→ENU) and q_B = (0, 1, 0, 0) (FLU→FRD), expanded:
    this runs in the 1 kHz loop's neighbourhood, where a generic rotation object costs too much.
    """
    w, x, y, z = _quat(q_wxyz)
    out = np.array([_HALF_SQRT2 * (w + z), _HALF_SQRT2 * (x + y), _HALF_SQRT2 * (x - y), _HALF_SQRT2 * (w - z)])
    return -out if out[0] < 0 else out


quaternion_enu_flu_to_ned_frd = quaternion_ned_frd_to_enu_flu


def euler_ned_to_quaternion_enu_flu(roll: float, pitch: float, yaw: float) -> FloatArray:
    """MAVLink ATTITUDE (ZYX Euler of FRD in NED, rad) as the FLU→ENU quaternion (w, x, y, z)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q_ned = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
             cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
    return quaternion_ned_frd_to_enu_flu(q_ned)


def rotate(q_wxyz: Vector, v: Vector) -> FloatArray:
    """Rotate ``v`` by the quaternion (body vector → world vector for an attitude quaternion)."""
    w, x, y, z = _quat(q_wxyz)
    a = _vec3(v)
    vx, vy, vz = float(a[0]), float(a[1]), float(a[2])
    # v' = v + 2w (u × v) + 2 u × (u × v), u = (x, y, z)
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return np.array([vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx])


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """Heading clockwise from north (NED) to counter-clockwise from east (ENU), wrapped to (−π, π]."""
    return _wrap(math.pi / 2 - yaw_ned)


yaw_enu_to_ned = yaw_ned_to_enu


def _wrap(angle: float) -> float:
    wrapped = math.remainder(angle, 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped
