"""Orientation and SE(3) trajectories (docs/control-and-planning.md#orientation).

Euler angles are never splined (wrap at ±π, gimbal lock). The rotation vector relative to a reference attitude is:
R(t) = R_ref·Exp(φ(t)), φ a MINCO curve through the waypoint rotation vectors, unwrapped so that consecutive ones
are as close as possible (< π apart for waypoints less than π apart on SO(3)). Since R_ref is constant,
RᵀṘ = [J_r(φ) φ̇]×, so the body angular velocity is ω_b = J_r(φ)φ̇ and ω̇_b = J_r φ̈ + J̇_r φ̇; world = R·(body).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from aet_rt.kinematics.so3 import abc_coefficients, exp_so3, skew
from aet_rt.planning.errors import PlanningInputError
from aet_rt.planning.min_jerk import FloatArray, as_points
from aet_rt.planning.minco import MincoTrajectory, solve_minco

GRAVITY = 9.80665
_SERIES_BELOW = 2e-2


def log_so3(R: FloatArray) -> FloatArray:
    """Rotation vectors (angle in [0, π]) of rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=np.float64)
    out: FloatArray = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(*R.shape[:-2], 3)
    return out


def _derivative_coefficients(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """B₁ = B'(θ)/θ and C₁ = C'(θ)/θ for B = (1 − cos θ)/θ², C = (θ − sin θ)/θ³, with their series near 0."""
    small = theta < _SERIES_BELOW
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    B1 = np.where(small, -1.0 / 12.0 + t2 / 180.0, (t * np.sin(t) - 2.0 * (1.0 - np.cos(t))) / t**4)
    C1 = np.where(small, -1.0 / 60.0 + t2 / 1260.0, (t * (1.0 - np.cos(t)) - 3.0 * (t - np.sin(t))) / t**5)
    return B1, C1


def right_jacobian(phi: FloatArray) -> FloatArray:
    """J_r(φ) = I − B K + C K², K = [φ]×, shape (..., 3, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    _, B, C = abc_coefficients(np.linalg.norm(phi, axis=-1))
    K = skew(phi)
    out: FloatArray = np.eye(3) - B[..., None, None] * K + C[..., None, None] * (K @ K)
    return out


def right_jacobian_rate(phi: FloatArray, phi_dot: FloatArray) -> FloatArray:
    """d/dt J_r(φ(t)) for φ̇ = ``phi_dot``, shape (..., 3, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    theta = np.linalg.norm(phi, axis=-1)
    _, B, C = abc_coefficients(theta)
    B1, C1 = _derivative_coefficients(theta)
    s = np.einsum("...i,...i->...", phi, phi_dot)
    K, Kd = skew(phi), skew(phi_dot)
    out: FloatArray = (
        -(B1 * s)[..., None, None] * K
        - B[..., None, None] * Kd
        + (C1 * s)[..., None, None] * (K @ K)
        + C[..., None, None] * (Kd @ K + K @ Kd)
    )
    return out


def unwrap_rotation_vectors(phi: ArrayLike) -> FloatArray:
    """Replace each rotation vector θu by the equivalent (θ + 2πn)u nearest to its predecessor, (K, 3)."""
    P = as_points(phi, "phi", 2).copy()
    for k in range(1, P.shape[0]):
        theta = float(np.linalg.norm(P[k]))
        if theta > 1e-12:
            u = P[k] / theta
        else:
            prev = float(np.linalg.norm(P[k - 1]))
            u = P[k - 1] / prev if prev > 1e-12 else np.array([1.0, 0.0, 0.0])
        n = np.round((float(u @ P[k - 1]) - theta) / (2.0 * np.pi)) + np.arange(-1, 2)
        cands = (theta + 2.0 * np.pi * n)[:, None] * u
        P[k] = cands[int(np.argmin(np.linalg.norm(cands - P[k - 1], axis=1)))]
    return P


def _rotations(R: ArrayLike, argument: str) -> FloatArray:
    Rs = as_points(R, argument)
    if Rs.ndim != 3 or Rs.shape[1:] != (3, 3):
        raise PlanningInputError(argument, f"must be rotation matrices (K, 3, 3), got {Rs.shape}")
    if np.abs(np.swapaxes(Rs, 1, 2) @ Rs - np.eye(3)).max() > 1e-6 or np.any(np.linalg.det(Rs) < 0):
        raise PlanningInputError(argument, "are not proper rotation matrices")
    return Rs


@dataclass(frozen=True, slots=True)
class RotationSpline:
    """R(t) = R_ref·Exp(φ(t)) with φ a MINCO curve (3-D)."""

    reference: FloatArray  # R_ref, (3, 3)
    phi: MincoTrajectory

    @classmethod
    def through(
        cls, rotations: ArrayLike, durations: ArrayLike, reference: ArrayLike | None = None
    ) -> RotationSpline:
        """Through K rotations (K, 3, 3) with K − 1 durations, at rest at both ends; R_ref defaults to the first."""
        Rs = _rotations(rotations, "rotations")
        R_ref = Rs[0] if reference is None else _rotations(np.asarray(reference)[None], "reference")[0]
        phi = unwrap_rotation_vectors(log_so3(np.swapaxes(R_ref, 0, 1)[None] @ Rs))
        rest = np.zeros((2, 3))
        traj = solve_minco(np.vstack([phi[0], rest]), np.vstack([phi[-1], rest]), phi[1:-1], durations)
        return cls(R_ref.copy(), traj)

    @property
    def total_duration(self) -> float:
        return self.phi.total_duration

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """R (…, 3, 3), world angular velocity ω (…, 3) and world angular acceleration ω̇ (…, 3) at times t."""
        phi, phi_d, phi_dd = (self.phi.evaluate(t, k) for k in range(3))
        R = self.reference @ exp_so3(phi)
        Jr = right_jacobian(phi)
        w_b = np.einsum("...ij,...j->...i", Jr, phi_d)
        wd_b = np.einsum("...ij,...j->...i", Jr, phi_dd) + np.einsum(
            "...ij,...j->...i", right_jacobian_rate(phi, phi_d), phi_d
        )
        return R, np.einsum("...ij,...j->...i", R, w_b), np.einsum("...ij,...j->...i", R, wd_b)


@dataclass(frozen=True, slots=True)
class Se3Sample:
    pose: FloatArray  # T_I (…, 4, 4)
    twist: FloatArray  # (v, ω), world axes, (…, 6)
    accel: FloatArray  # (a, ω̇), world axes, (…, 6)


@dataclass(frozen=True, slots=True)
class Se3Trajectory:
    """Position MINCO and rotation spline on one time axis."""

    position: MincoTrajectory
    rotation: RotationSpline

    def __post_init__(self) -> None:
        if abs(self.position.total_duration - self.rotation.total_duration) > 1e-9:
            raise PlanningInputError("durations", "position and rotation trajectories must have the same length")

    @classmethod
    def through(cls, poses: ArrayLike, durations: ArrayLike) -> Se3Trajectory:
        """Through K poses (K, 4, 4), at rest at both ends."""
        T = as_points(poses, "poses")
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise PlanningInputError("poses", f"must be (K, 4, 4), got {T.shape}")
        p = T[:, :3, 3]
        rest = np.zeros((2, 3))
        pos = solve_minco(np.vstack([p[0], rest]), np.vstack([p[-1], rest]), p[1:-1], durations)
        return cls(pos, RotationSpline.through(T[:, :3, :3], durations))

    @property
    def total_duration(self) -> float:
        return self.position.total_duration

    def sample(self, t: ArrayLike) -> Se3Sample:
        p, v, a = (self.position.evaluate(t, k) for k in range(3))
        R, w, wd = self.rotation.sample(t)
        pose = np.zeros((*R.shape[:-2], 4, 4))
        pose[..., :3, :3] = R
        pose[..., :3, 3] = p
        pose[..., 3, 3] = 1.0
        return Se3Sample(pose, np.concatenate([v, w], axis=-1), np.concatenate([a, wd], axis=-1))


def flat_attitude(acceleration: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """UAV attitude R_I^V predicted by differential flatness: thrust axis z_V ∥ a + g e_z, heading ``yaw``.

    Same construction as the position controller's attitude set-point; shape (…, 3, 3).
    """
    a = np.asarray(acceleration, dtype=np.float64)
    yaw_a = np.asarray(yaw, dtype=np.float64)
    f = a + np.array([0.0, 0.0, GRAVITY])
    if np.any(f[..., 2] <= 0.0):
        raise PlanningInputError("acceleration", "planned acceleration leaves no upward thrust (free fall or worse)")
    z = f / np.linalg.norm(f, axis=-1, keepdims=True)
    x_c = np.stack([np.cos(yaw_a), np.sin(yaw_a), np.zeros_like(yaw_a)], axis=-1)
    y = np.cross(z, x_c)
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    out: FloatArray = np.stack([np.cross(y, z), y, z], axis=-1)
    return out
