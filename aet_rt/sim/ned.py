"""NED/FRD ↔ ENU/FLU at the emulated flight board's MAVLink edge.

The sim's world is z up and its body FLU (:mod:`aet_rt.sim.quadrotor`); the world axes are taken as ENU (x east,
y north), the ROS REP 103 convention the runtime's MAVLink driver uses too, so a heading of 0 in the sim points
east and reads as yaw 90° in MAVLink. Both changes of axes are rotations by π, so each map is its own inverse.
(The runtime's driver keeps its own copy in ``aet_rt.devices.frames`` on another branch; the lead may merge them.)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]

ENU_NED: FloatArray = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""World change of axes, ENU ↔ NED (symmetric, involutive)."""
FLU_FRD: FloatArray = np.diag([1.0, -1.0, -1.0])
"""Body change of axes, FLU ↔ FRD (involutive)."""


def world_to_ned(v: FloatArray) -> FloatArray:
    """A world vector (position, velocity, acceleration) ENU → NED; also NED → ENU."""
    a = np.asarray(v, dtype=np.float64)
    return np.array([a[1], a[0], -a[2]])


ned_to_world = world_to_ned


def body_to_frd(v: FloatArray) -> FloatArray:
    """A body vector (rate, specific force, body velocity) FLU → FRD; also FRD → FLU."""
    a = np.asarray(v, dtype=np.float64)
    return np.array([a[0], -a[1], -a[2]])


frd_to_body = body_to_frd


def attitude_to_ned(R: FloatArray) -> FloatArray:
    """R_I^V (body FLU → world ENU) as the rotation body FRD → world NED."""
    out: FloatArray = ENU_NED @ np.asarray(R, dtype=np.float64) @ FLU_FRD
    return out


attitude_from_ned = attitude_to_ned


def quaternion_ned(R: FloatArray) -> FloatArray:
    """MAVLink attitude quaternion (w, x, y, z), FRD → NED, w ≥ 0, from the sim's R_I^V."""
    x, y, z, w = Rotation.from_matrix(attitude_to_ned(R)).as_quat()
    q = np.array([w, x, y, z])
    out: FloatArray = -q if w < 0 else q
    return out


def attitude_from_quaternion_ned(q_wxyz: FloatArray) -> FloatArray:
    """The sim's R_I^V from a MAVLink quaternion (w, x, y, z) FRD → NED (normalised first).

    Raises ValueError for a quaternion without direction (zero, NaN).
    """
    q = np.asarray(q_wxyz, dtype=np.float64)
    norm = float(np.linalg.norm(q))
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-6:
        raise ValueError(f"quaternion {q.tolist()} has no direction")
    R_ned = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    return attitude_from_ned(R_ned)


def euler_ned(R: FloatArray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad, ZYX intrinsic, of the NED/FRD attitude — MAVLink ATTITUDE's angles."""
    yaw, pitch, roll = Rotation.from_matrix(attitude_to_ned(R)).as_euler("ZYX")
    return float(roll), float(pitch), float(yaw)


def yaw_ned_to_world(yaw_ned: float) -> float:
    """Heading clockwise from north (NED) → counter-clockwise from east (ENU); also the inverse."""
    return float(np.arctan2(np.cos(yaw_ned), np.sin(yaw_ned)))


yaw_world_to_ned = yaw_ned_to_world
