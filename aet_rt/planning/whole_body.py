"""Whole-body IK (KINEMATICS.md §10) and the arm's predicted COM motion for the UAV controller's feed-forward.

The tool pose fixes 6 of the 9 unknowns (UAV position, arm configuration), so a secondary cost picks one member of
the 3-D solution family: stay near the planned UAV position, stay near the previous arm solution, keep away from the
bending limits (the dexterity proxy used here: margin to the limit disks). The UAV attitude is not free: it is the
one the plan implies by differential flatness (thrust axis ∥ a + g e_z, yaw from the plan) — a 5° tilt moves the
tip of the straight arm by ≈ 6.7 cm, so it enters T_I^V.

Strategy: solve the arm IK at the planned UAV pose first; keep it if it converges with margin. Otherwise move the
UAV: weighted least-norm Gauss–Newton steps on the tool error over (δp, q), with the secondary cost descended in
the task null space, then the arm IK again (ArmModel.solve_ik, frame "V") at the moved UAV pose for the final,
tolerance-checked answer.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike

from aet_rt.control.uav import ArmFeedForward, UavSetpoint
from aet_rt.kinematics import fast
from aet_rt.kinematics.ik import IkReason, IkResult
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmShape
from aet_rt.planning.errors import PlanningInputError
from aet_rt.planning.min_jerk import FloatArray, as_points
from aet_rt.planning.rotation import flat_attitude, log_so3


class WholeBodyReason(StrEnum):
    ARM_ONLY = "arm_only"  # the arm reaches the target from the planned UAV pose, with margin
    UAV_MOVED = "uav_moved"  # the UAV was moved off its plan so that the arm reaches with margin
    NO_SOLUTION = "no_solution"  # no UAV offset within bounds lets the arm reach the target


@dataclass(frozen=True, slots=True)
class WholeBodyParams:
    uav_weight: float = 1.0  # metric weight of a UAV offset [1/m²]
    arm_weight: float = 0.02  # metric weight of an arm change [1/rad²]: the arm moves first
    limit_weight: float = 0.05  # weight of the bending-margin barrier
    limit_start: float = 0.6  # bending ratio where the barrier starts
    dexterity_ratio: float = 0.85  # accept the planned UAV pose if no section bends beyond this share of α_max
    max_uav_offset_m: float = 0.6
    iterations: int = 25
    step_tolerance: float = 1e-4  # stop when no coordinate of (δp [m], q [rad]) moves more than this
    rho_m_per_rad: float = 0.1
    damping: float = 1e-4
    motor_travel: bool = True  # a solution whose motors leave their travel range is a failure


@dataclass(frozen=True, slots=True)
class WholeBodyResult:
    success: bool
    reason: WholeBodyReason
    uav_position: FloatArray  # chosen p_I^V, (3,)
    uav_attitude: FloatArray  # predicted R_I^V (flatness), (3, 3)
    shape: ArmShape
    position_error_mm: float  # tool position error in the world
    rotation_error_deg: float
    uav_offset_m: float  # |chosen − planned UAV position|
    bending_ratio_max: float
    ik: IkResult


def uav_pose(position: FloatArray, R_IV: FloatArray) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = R_IV
    T[:3, 3] = position
    return T


class WholeBodyIk:
    """Whole-body IK for one arm model; ``solve`` per target (e.g. at 100 Hz along a planned trajectory)."""

    def __init__(self, model: ArmModel, params: WholeBodyParams | None = None) -> None:
        self.model = model
        self.params = params or WholeBodyParams()

    def solve(
        self, target: ArrayLike, plan: UavSetpoint, previous: ArmShape | None = None, mode: str = "6d"
    ) -> WholeBodyResult:
        """Tool pose ``target`` (4×4, world) given the planned UAV state ``plan`` and the last arm solution."""
        T_d = as_points(target, "target")
        if T_d.shape != (4, 4):
            raise PlanningInputError("target", f"must be a 4×4 pose, got {T_d.shape}")
        p_ref = as_points(plan.position_m, "plan.position_m", 1)
        R_IV = flat_attitude(as_points(plan.acceleration_m_s2, "plan.acceleration_m_s2", 1), plan.yaw_rad)
        # With a previous solution one warm attempt decides (as the 100 Hz tracker does): a cold multi-start
        # search for a target the arm cannot reach with margin from here would only cost time.
        res = self._arm_ik(T_d, p_ref, R_IV, previous, mode, cold=previous is None)
        ratio = float(self.model.check_limits(res.shape).bending_ratio.max())
        if res.success and ratio <= self.params.dexterity_ratio:
            return self._result(T_d, p_ref, p_ref, R_IV, res, WholeBodyReason.ARM_ONLY, mode)
        q_prev = previous.q if previous is not None else res.shape.q
        delta, q = self._move_uav(T_d, p_ref, R_IV, res.shape.q, q_prev, mode)
        moved = self._arm_ik(T_d, p_ref + delta, R_IV, ArmShape(q.reshape(3, 2)), mode, cold=True)
        reason = WholeBodyReason.UAV_MOVED if moved.success else WholeBodyReason.NO_SOLUTION
        if not moved.success and res.success:  # keep the margin-poor but valid arm-only answer
            return self._result(T_d, p_ref, p_ref, R_IV, res, WholeBodyReason.ARM_ONLY, mode)
        return self._result(T_d, p_ref, p_ref + delta, R_IV, moved, reason, mode)

    # -- pieces ------------------------------------------------------------------------------------------------
    def _arm_ik(
        self, T_d: FloatArray, p: FloatArray, R_IV: FloatArray, seed: ArmShape | None, mode: str, cold: bool
    ) -> IkResult:
        T_VE = np.linalg.inv(uav_pose(p, R_IV)) @ T_d
        if cold or seed is None:
            return self.model.solve_ik(T_VE, seed, mode=mode, frame="V", motor_travel=self.params.motor_travel)
        res = self.model.ik_solver.solve(np.linalg.inv(self.model.T_VB) @ T_VE, seed, mode=mode, cold_fallback=False)
        if res.success and self.params.motor_travel and not np.all(self.model.check_limits(res.shape).travel_ok):
            return replace(res, success=False, reason=IkReason.MOTOR_TRAVEL)
        return res

    def tool_pose(self, position: FloatArray, R_IV: FloatArray, shape: ArmShape | FloatArray) -> FloatArray:
        """T_I^E for a UAV pose and an arm shape."""
        out: FloatArray = uav_pose(position, R_IV) @ self.model.tip_pose(shape, frame="V")
        return out

    def _error(self, T_d: FloatArray, T: FloatArray, mode: str) -> FloatArray:
        ep = T_d[:3, 3] - T[:3, 3]
        er = np.cross(T[:3, 2], T_d[:3, 2]) if mode == "5d" else log_so3(T_d[:3, :3] @ T[:3, :3].T)
        return np.concatenate([ep, self.params.rho_m_per_rad * er])

    def _barrier_gradient(self, q: FloatArray) -> FloatArray:
        P = self.params
        w = q.reshape(3, 2)
        amax = self.model.geometry.alpha_max_rad
        alpha = np.hypot(w[:, 0], w[:, 1])
        excess = np.maximum(alpha / amax - P.limit_start, 0.0)
        scale = 2.0 * excess / (1.0 - P.limit_start) ** 2 / (amax * np.maximum(alpha, 1e-12))
        return (scale[:, None] * w).reshape(6)

    def _move_uav(
        self, T_d: FloatArray, p_ref: FloatArray, R_IV: FloatArray, q0: FloatArray, q_prev: FloatArray, mode: str
    ) -> tuple[FloatArray, FloatArray]:
        """Weighted least-norm tool-error steps over x = (δp, q) plus null-space descent of the secondary cost."""
        P = self.params
        m, g = self.model, self.model.geometry
        L = (float(g.lengths_m[0]), float(g.lengths_m[1]), float(g.lengths_m[2]))
        tool = (float(g.tool_m[0]), float(g.tool_m[1]), float(g.tool_m[2]))
        T_IB0 = uav_pose(p_ref, R_IV) @ m.T_VB  # base pose at the planned UAV position
        R_IB = T_IB0[:3, :3]
        winv = np.concatenate([np.full(3, 1.0 / P.uav_weight), np.full(6, 1.0 / P.arm_weight)])
        J = np.zeros((6, 9))
        J[:3, :3] = np.eye(3)
        delta, q = np.zeros(3), np.array(q0, dtype=np.float64)
        for _ in range(P.iterations):
            p_B, R_B, cols = fast.fk_jacobian(q.tolist(), L, tool)
            T = np.eye(4)
            T[:3, :3] = R_IB @ np.reshape(R_B, (3, 3))
            T[:3, 3] = R_IB @ np.asarray(p_B) + T_IB0[:3, 3] + delta
            e = self._error(T_d, T, mode)
            Jb = np.asarray(cols).T
            J[:3, 3:] = R_IB @ Jb[:3]
            J[3:, 3:] = P.rho_m_per_rad * (R_IB @ Jb[3:])
            if mode == "5d":  # only the tool axis counts: drop the twist about it
                z = T[:3, 2]
                J[3:] -= np.outer(z, z) @ J[3:]
            JW = J * winv
            pinv = JW.T @ np.linalg.inv(JW @ J.T + P.damping * np.eye(6))
            grad = np.concatenate(
                [P.uav_weight * delta, P.arm_weight * (q - q_prev) + P.limit_weight * self._barrier_gradient(q)]
            )
            secondary = -(winv * grad)
            step = pinv @ e + 0.5 * (secondary - pinv @ (J @ secondary))
            delta = delta + step[:3]
            off = float(np.linalg.norm(delta))
            if off > P.max_uav_offset_m:
                delta *= P.max_uav_offset_m / off
            q = m.project_to_limits(q + step[3:]).q.copy()
            if float(np.abs(step).max()) < P.step_tolerance:
                break
        return delta, q

    def _result(
        self,
        T_d: FloatArray,
        p_ref: FloatArray,
        p: FloatArray,
        R_IV: FloatArray,
        ik: IkResult,
        reason: WholeBodyReason,
        mode: str,
    ) -> WholeBodyResult:
        T = self.tool_pose(p, R_IV, ik.shape)
        e = self._error(T_d, T, mode)
        return WholeBodyResult(
            success=ik.success,
            reason=reason,
            uav_position=np.array(p, dtype=np.float64),
            uav_attitude=R_IV,
            shape=ik.shape,
            position_error_mm=float(np.linalg.norm(e[:3])) * 1000.0,
            rotation_error_deg=float(np.degrees(np.linalg.norm(e[3:]) / self.params.rho_m_per_rad)),
            uav_offset_m=float(np.linalg.norm(p - p_ref)),
            bending_ratio_max=float(self.model.check_limits(ik.shape).bending_ratio.max()),
            ik=ik,
        )


@dataclass(frozen=True, slots=True)
class ArmMotion:
    """The arm's COM along a planned arm trajectory, ready for the UAV controller's feed-forward."""

    times: FloatArray  # (N,)
    mass_kg: float
    com_body_m: FloatArray  # COM in V, (N, 3)
    com_accel_world_m_s2: FloatArray  # COM acceleration relative to the UAV, world axes, (N, 3)
    com_moment_body_nm: FloatArray  # gravity moment about the UAV centre, body axes, (N, 3)

    def feed_forward(self, i: int) -> ArmFeedForward:
        return ArmFeedForward(self.mass_kg, self.com_accel_world_m_s2[i].copy(), self.com_moment_body_nm[i].copy())


def predicted_arm_motion(
    model: ArmModel, times: ArrayLike, shapes: ArmShape | FloatArray, R_IV: ArrayLike | None = None
) -> ArmMotion:
    """COM relative acceleration by finite differences of ArmModel.com along the plan (second order, any spacing).

    ``shapes`` (N, 3, 2) at strictly increasing ``times`` (N ≥ 3); ``R_IV`` one (3, 3) or (N, 3, 3) planned UAV
    attitude (level if None). The relative acceleration is R_IV·c̈_V: the UAV's own rotation rate is left out.
    """
    t = as_points(times, "times", 1)
    w = shapes.w if isinstance(shapes, ArmShape) else np.asarray(shapes, dtype=np.float64)
    if t.shape[0] < 3 or np.any(np.diff(t) <= 0.0):
        raise PlanningInputError("times", "need at least three strictly increasing times")
    if w.shape != (t.shape[0], 3, 2):
        raise PlanningInputError("shapes", f"need one (3, 2) shape per time, got {w.shape}")
    R = np.broadcast_to(np.eye(3) if R_IV is None else as_points(R_IV, "R_IV"), (t.shape[0], 3, 3))
    c_B = model.com(w)
    c_V = c_B @ model.T_VB[:3, :3].T + model.T_VB[:3, 3]
    acc_V = np.gradient(np.gradient(c_V, t, axis=0, edge_order=2), t, axis=0, edge_order=2)
    tau_world = model.com_moment(w, np.array(R))
    return ArmMotion(
        times=t,
        mass_kg=model.mass_kg,
        com_body_m=c_V,
        com_accel_world_m_s2=np.einsum("nij,nj->ni", R, acc_V),
        com_moment_body_nm=np.einsum("nji,nj->ni", R, tau_world),
    )
