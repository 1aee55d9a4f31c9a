"""Whole-body IK and the arm's predicted COM motion for the UAV controller's feed-forward.

Equations: docs/control-and-planning.md#whole-body-ik.

The tool pose fixes 6 of the 9 unknowns (UAV position, arm configuration), so a secondary cost picks one member of
the 3-D solution family: stay near the planned UAV position, stay near the previous arm solution, keep away from the
bending limits (the dexterity proxy used here: margin to the limit disks). The UAV attitude is not free: it is the
one the plan implies by differential flatness (thrust axis ∥ a + g e_z, yaw from the plan) — a 5° tilt moves the
tip of the straight arm by ≈ 6.7 cm, so it enters T_I^V.

Strategy: solve the arm IK at the planned UAV pose first; keep it if it converges with margin. Otherwise move the
UAV: bounded nonlinear least squares (scipy ``least_squares``, trust region) over (δp, q) on the heavily weighted
tool error plus the secondary cost (UAV offset, arm change, barriers on the bending and motor-travel ratios), then
the arm IK again (ArmModel.solve_ik, frame "V") at the moved UAV pose for the final, tolerance-checked answer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

from aet_rt.control.uav import ArmFeedForward, UavReference
from aet_rt.kinematics import tip_kinematics
from aet_rt.kinematics.ik import IkReason, IkResult
from aet_rt.kinematics.model import ArmModel
from aet_rt.kinematics.shape import ArmConfiguration
from aet_rt.planning.errors import PlanningInputError
from aet_rt.planning.min_jerk import FloatArray, as_points
from aet_rt.planning.rotation import flat_attitude, log_so3, right_jacobian


class WholeBodyReason(StrEnum):
    ARM_ONLY = "arm_only"  # the arm reaches the target from the planned UAV pose, with margin
    UAV_MOVED = "uav_moved"  # the UAV was moved off its plan so that the arm reaches with margin
    NO_SOLUTION = "no_solution"  # no UAV offset within bounds lets the arm reach the target


@dataclass(frozen=True, slots=True)
class WholeBodyParams:
    task_weight: float = 1000.0  # tool error residual per metre (1 mm → 1): the tool pose dominates
    uav_weight: float = 1.0  # cost of a UAV offset [1/m²]
    arm_weight: float = 0.1  # cost of an arm change from the previous solution [1/rad²]: the arm moves first
    limit_weight: float = 1.0  # weight of the margin barriers (bending disks and motor travel)
    limit_start: float = 0.6  # share of a limit where its barrier starts
    dexterity_ratio: float = 0.85  # accept the planned UAV pose if no bending/travel exceeds this share of its limit
    max_uav_offset_m: float = 0.6  # per axis
    iterations: int = 30  # residual evaluations of the least-squares search
    step_tolerance: float = 1e-6
    rho_m_per_rad: float = 0.1
    motor_travel: bool = True  # a solution whose motors leave their travel range is a failure


@dataclass(frozen=True, slots=True)
class WholeBodyResult:
    success: bool
    reason: WholeBodyReason
    uav_position: FloatArray  # chosen p_I^V, (3,)
    uav_attitude: FloatArray  # predicted R_I^V (flatness), (3, 3)
    shape: ArmConfiguration
    position_error_mm: float  # tool position error in the world
    rotation_error_deg: float
    uav_offset_m: float  # |chosen − planned UAV position|
    bending_ratio_max: float  # largest |w_i| / α_max,i
    travel_ratio_max: float  # largest |D_j| / travel limit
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
        # The motor map is affine: D = D(0) + A q (mm), so the travel barrier's gradient needs A only.
        zero = model.motors_from_shape(np.zeros((3, 2)))
        self._motor_matrix = (model.motors_from_shape(np.eye(6).reshape(6, 3, 2)) - zero).T
        self._travel_mm = model.geometry.travel_limit_m * 1000.0

    def solve(
        self, target: ArrayLike, plan: UavReference, previous: ArmConfiguration | None = None, mode: str = "6d"
    ) -> WholeBodyResult:
        """Tool pose ``target`` (4×4, world) given the planned UAV state ``plan`` and the last arm solution."""
        if mode not in ("6d", "5d"):
            raise PlanningInputError("mode", f"must be '6d' (full pose) or '5d' (position + tool axis), got {mode!r}")
        T_d = as_points(target, "target")
        if T_d.shape != (4, 4):
            raise PlanningInputError("target", f"must be a 4×4 pose, got {T_d.shape}")
        p_ref = as_points(plan.position_m, "plan.position_m", 1)
        R_IV = flat_attitude(as_points(plan.acceleration_m_s2, "plan.acceleration_m_s2", 1), plan.yaw_rad)
        # With a previous solution one warm attempt decides (as the 100 Hz tracker does): a cold multi-start
        # search for a target the arm cannot reach with margin from here would only cost time.
        res = self._arm_ik(T_d, p_ref, R_IV, previous, mode, cold=previous is None)
        if res.success and self._limit_ratio(res.shape) <= self.params.dexterity_ratio:
            return self._result(T_d, p_ref, p_ref, R_IV, res, WholeBodyReason.ARM_ONLY, mode)
        q_prev = previous.q if previous is not None else res.shape.q
        delta, q = self._move_uav(T_d, p_ref, R_IV, res.shape.q, q_prev, mode)
        moved = self._arm_ik(T_d, p_ref + delta, R_IV, ArmConfiguration(q.reshape(3, 2)), mode, cold=True)
        reason = WholeBodyReason.UAV_MOVED if moved.success else WholeBodyReason.NO_SOLUTION
        if not moved.success and res.success:  # keep the margin-poor but valid arm-only answer
            return self._result(T_d, p_ref, p_ref, R_IV, res, WholeBodyReason.ARM_ONLY, mode)
        return self._result(T_d, p_ref, p_ref + delta, R_IV, moved, reason, mode)

    def track(
        self, targets: ArrayLike, plans: Sequence[UavReference], initial: ArmConfiguration | None = None,
        mode: str = "6d",
    ) -> list[WholeBodyResult]:
        """Solve along a plan (e.g. 100 Hz samples), each solve seeded with the last successful arm shape."""
        T = as_points(targets, "targets")
        if T.ndim != 3 or T.shape[1:] != (4, 4) or T.shape[0] != len(plans):
            raise PlanningInputError("targets", f"need one 4×4 pose per plan sample, got {T.shape} for {len(plans)}")
        out: list[WholeBodyResult] = []
        previous = initial
        for target, plan in zip(T, plans, strict=True):
            res = self.solve(target, plan, previous, mode)
            if res.success:
                previous = res.shape
            out.append(res)
        return out

    # -- pieces ------------------------------------------------------------------------------------------------
    def _arm_ik(
        self, T_d: FloatArray, p: FloatArray, R_IV: FloatArray, seed: ArmConfiguration | None, mode: str, cold: bool
    ) -> IkResult:
        T_VE = np.linalg.inv(uav_pose(p, R_IV)) @ T_d
        if cold or seed is None:
            return self.model.solve_ik(T_VE, seed, mode=mode, frame="V", motor_travel=self.params.motor_travel)
        res = self.model.ik_solver.solve(np.linalg.inv(self.model.T_VB) @ T_VE, seed, mode=mode, cold_fallback=False)
        if res.success and self.params.motor_travel and not np.all(self.model.check_limits(res.shape).travel_ok):
            return replace(res, success=False, reason=IkReason.MOTOR_TRAVEL)
        return res

    def tool_pose(self, position: FloatArray, R_IV: FloatArray, shape: ArmConfiguration | FloatArray) -> FloatArray:
        """T_I^E for a UAV pose and an arm shape."""
        out: FloatArray = uav_pose(position, R_IV) @ self.model.tip_pose(shape, frame="V")
        return out

    def _error(self, T_d: FloatArray, T: FloatArray, mode: str) -> FloatArray:
        ep = T_d[:3, 3] - T[:3, 3]
        er = np.cross(T[:3, 2], T_d[:3, 2]) if mode == "5d" else log_so3(T_d[:3, :3] @ T[:3, :3].T)
        return np.concatenate([ep, self.params.rho_m_per_rad * er])

    def _limit_ratio(self, shape: ArmConfiguration) -> float:
        report = self.model.check_limits(shape)
        return float(max(report.bending_ratio.max(), report.travel_ratio.max()))

    def _margins(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Barrier residuals max(0, r − r0)/(1 − r0) of the bending and travel ratios, and their Jacobian (9, 6)."""
        P = self.params
        k = 1.0 / (1.0 - P.limit_start)
        w = q.reshape(3, 2)
        amax = self.model.geometry.alpha_max_rad
        alpha = np.hypot(w[:, 0], w[:, 1])
        D = self.model.motors_from_shape(w)
        ratio = np.concatenate([alpha / amax, np.abs(D) / self._travel_mm])
        active = ratio > P.limit_start
        res = k * np.maximum(ratio - P.limit_start, 0.0)
        jac = np.zeros((9, 6))
        for i in range(3):
            jac[i, 2 * i : 2 * i + 2] = k * w[i] / (amax[i] * max(float(alpha[i]), 1e-12))
        jac[3:] = k * (np.sign(D) / self._travel_mm)[:, None] * self._motor_matrix
        jac[~active] = 0.0
        return res, jac

    def _move_uav(
        self, T_d: FloatArray, p_ref: FloatArray, R_IV: FloatArray, q0: FloatArray, q_prev: FloatArray, mode: str
    ) -> tuple[FloatArray, FloatArray]:
        """Least squares over x = (δp, q): the tool error (heavily weighted) plus the secondary cost."""
        P = self.params
        m, g = self.model, self.model.geometry
        L = (float(g.lengths_m[0]), float(g.lengths_m[1]), float(g.lengths_m[2]))
        tool = (float(g.tool_m[0]), float(g.tool_m[1]), float(g.tool_m[2]))
        T_IB0 = uav_pose(p_ref, R_IV) @ m.T_VB  # base pose at the planned UAV position
        R_IB = T_IB0[:3, :3]
        su, sa, sl = np.sqrt(P.uav_weight), np.sqrt(P.arm_weight), np.sqrt(P.limit_weight)

        def evaluate(x: FloatArray) -> tuple[FloatArray, FloatArray]:
            delta, q = x[:3], x[3:]
            p_B, R_B, cols = tip_kinematics.fk_jacobian(q.tolist(), L, tool)
            R = R_IB @ np.reshape(R_B, (3, 3))
            p = R_IB @ np.asarray(p_B) + T_IB0[:3, 3] + delta
            Jb = np.asarray(cols).T
            omega = R_IB @ Jb[3:]  # world angular velocity per unit q
            if mode == "5d":
                z, zd = R[:, 2], T_d[:3, 2]
                e_r = np.cross(z, zd)
                de_r = (np.outer(z, zd) - float(z @ zd) * np.eye(3)) @ omega  # d(z × z_d) = (ω × z) × z_d
            else:
                e_r = log_so3(T_d[:3, :3] @ R.T)
                de_r = -np.linalg.solve(right_jacobian(e_r), omega)  # Log(E·Exp(−ω dt)) ≈ Log E − J_r⁻¹ ω dt
            margin, dmargin = self._margins(q)
            r = np.concatenate(
                [P.task_weight * (T_d[:3, 3] - p), P.task_weight * P.rho_m_per_rad * e_r, su * delta, sa * (q - q_prev),
                 sl * margin]
            )
            J = np.zeros((r.shape[0], 9))
            J[:3, :3] = -P.task_weight * np.eye(3)
            J[:3, 3:] = -P.task_weight * (R_IB @ Jb[:3])
            J[3:6, 3:] = P.task_weight * P.rho_m_per_rad * de_r
            J[6:9, :3] = su * np.eye(3)
            J[9:15, 3:] = sa * np.eye(6)
            J[15:, 3:] = sl * dmargin
            return r, J

        cache: dict[bytes, tuple[FloatArray, FloatArray]] = {}

        def cached(x: FloatArray) -> tuple[FloatArray, FloatArray]:
            key = x.tobytes()
            if key not in cache:
                cache.clear()
                cache[key] = evaluate(x)
            return cache[key]

        amax = np.repeat(g.alpha_max_rad, 2)
        ub = np.concatenate([np.full(3, P.max_uav_offset_m), amax])
        x0 = np.clip(np.concatenate([np.zeros(3), q0]), -0.999 * ub, 0.999 * ub)
        sol = least_squares(
            lambda x: cached(x)[0], x0, jac=lambda x: cached(x)[1], bounds=(-ub, ub), method="trf",
            max_nfev=P.iterations, xtol=P.step_tolerance,
        )
        x = np.asarray(sol.x, dtype=np.float64)
        return x[:3], m.project_to_limits(x[3:]).q.copy()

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
        report = self.model.check_limits(ik.shape)
        return WholeBodyResult(
            success=ik.success,
            reason=reason,
            uav_position=np.array(p, dtype=np.float64),
            uav_attitude=R_IV,
            shape=ik.shape,
            position_error_mm=float(np.linalg.norm(e[:3])) * 1000.0,
            rotation_error_deg=float(np.degrees(np.linalg.norm(e[3:]) / self.params.rho_m_per_rad)),
            uav_offset_m=float(np.linalg.norm(p - p_ref)),
            bending_ratio_max=float(report.bending_ratio.max()),
            travel_ratio_max=float(report.travel_ratio.max()),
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
    model: ArmModel, times: ArrayLike, shapes: ArmConfiguration | FloatArray, R_IV: ArrayLike | None = None
) -> ArmMotion:
    """COM relative acceleration by finite differences of ArmModel.com along the plan (second order, any spacing).

    ``shapes`` (N, 3, 2) at strictly increasing ``times`` (N ≥ 3); ``R_IV`` one (3, 3) or (N, 3, 3) planned UAV
    attitude (level if None). The relative acceleration is R_IV·c̈_V: the UAV's own rotation rate is left out.
    """
    t = as_points(times, "times", 1)
    w = shapes.w if isinstance(shapes, ArmConfiguration) else np.asarray(shapes, dtype=np.float64)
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
