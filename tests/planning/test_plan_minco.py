"""MINCO: banded = dense, C⁴ continuity, adjoint gradients vs finite differences, free v/a stationarity."""

from __future__ import annotations

import numpy as np
import pytest

from aet_rt.planning.errors import PlanningInputError
from aet_rt.planning.min_jerk import Quintic, basis
from aet_rt.planning.minco import (
    LOWER,
    UPPER,
    MincoTrajectory,
    allocate_durations,
    dense_matrix,
    minco_gradient,
    optimise_durations,
    solve_minco,
)


def _problem(M: int, d: int = 3, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(3, d)), rng.normal(size=(3, d)), rng.normal(size=(M - 1, d)), rng.uniform(0.4, 2.0, M)


def _rhs(start: np.ndarray, end: np.ndarray, q: np.ndarray, M: int) -> np.ndarray:
    b = np.zeros((6 * M, start.shape[1]))
    b[:3], b[6 * M - 3 :] = start, end
    for i in range(M - 1):
        b[3 + 6 * i] = q[i]
    return b


@pytest.mark.parametrize("M", [1, 2, 7, 40])
def test_banded_solution_equals_dense_solve(M: int) -> None:
    start, end, q, T = _problem(M, seed=M)
    A = dense_matrix(T)
    r, c = np.nonzero(A)
    assert (r - c).max() <= LOWER and (c - r).max() <= UPPER
    dense = np.linalg.solve(A, _rhs(start, end, q, M)).reshape(M, 6, 3)
    np.testing.assert_allclose(solve_minco(start, end, q, T).coeffs, dense, atol=1e-10, rtol=0)


def test_boundary_waypoints_and_c4_continuity() -> None:
    M = 9
    start, end, q, T = _problem(M)
    tr = solve_minco(start, end, q, T)
    for o in range(3):
        np.testing.assert_allclose(tr.evaluate(0.0, o), start[o], atol=1e-12)
        np.testing.assert_allclose(tr.evaluate(tr.total_duration, o), end[o], atol=1e-9)
    np.testing.assert_allclose(tr.end_derivatives(0)[:-1], q, atol=1e-10)
    for o in range(5):
        right = np.einsum("mk,mkd->md", basis(np.zeros(M - 1), o), tr.coeffs[1:])
        scale = max(1.0, float(np.abs(right).max()))
        np.testing.assert_allclose(tr.end_derivatives(o)[:-1], right, atol=1e-10 * scale)
    # the crackle (order 5) is not continuous in general: the continuity above is not vacuous
    jump = tr.end_derivatives(5)[:-1] - tr.coeffs[1:, 5] * 120.0
    assert np.abs(jump).max() > 1e-3


def test_gradients_match_finite_differences() -> None:
    M = 6
    start, end, q, T = _problem(M, seed=3)
    g = minco_gradient(solve_minco(start, end, q, T))
    h = 1e-6
    for i in range(M):
        dT = np.zeros(M)
        dT[i] = h
        fd = (solve_minco(start, end, q, T + dT).cost() - solve_minco(start, end, q, T - dT).cost()) / (2 * h)
        assert g.durations[i] == pytest.approx(fd, rel=1e-6, abs=1e-6)
    for i in range(M - 1):
        for k in range(3):
            dq = np.zeros_like(q)
            dq[i, k] = h
            fd = (solve_minco(start, end, q + dq, T).cost() - solve_minco(start, end, q - dq, T).cost()) / (2 * h)
            assert g.waypoints[i, k] == pytest.approx(fd, rel=1e-6, abs=1e-6)


def _cost_with_free_states(start: np.ndarray, end: np.ndarray, q: np.ndarray, T: np.ndarray, va: np.ndarray) -> float:
    """Jerk cost of independent quintics through q with interior velocities/accelerations ``va`` (M−1, 2, d)."""
    pts = np.vstack([start[:1], q, end[:1]])
    vel = np.vstack([start[1:2], va[:, 0], end[1:2]])
    acc = np.vstack([start[2:3], va[:, 1], end[2:3]])
    return sum(
        Quintic.from_boundary(pts[i], pts[i + 1], T[i], v0=vel[i], a0=acc[i], vT=vel[i + 1], aT=acc[i + 1]).cost()
        for i in range(len(T))
    )


def test_free_interior_velocity_and_acceleration_are_stationary() -> None:
    M = 5
    start, end, q, T = _problem(M, seed=5)
    tr = solve_minco(start, end, q, T)
    va = np.stack([tr.end_derivatives(1)[:-1], tr.end_derivatives(2)[:-1]], axis=1)
    J = _cost_with_free_states(start, end, q, T, va)
    assert pytest.approx(tr.cost(), rel=1e-10) == J
    h = 1e-5
    grad = np.zeros_like(va)
    for idx in np.ndindex(va.shape):
        e = np.zeros_like(va)
        e[idx] = h
        plus = _cost_with_free_states(start, end, q, T, va + e)
        grad[idx] = (plus - _cost_with_free_states(start, end, q, T, va - e)) / (2 * h)
    assert np.abs(grad).max() < 1e-5 * max(1.0, J)
    # and moving them anywhere costs more
    rng = np.random.default_rng(1)
    for _ in range(5):
        assert _cost_with_free_states(start, end, q, T, va + 0.05 * rng.normal(size=va.shape)) > J


def test_large_problem_is_correct() -> None:
    M = 1000
    start, end, q, T = _problem(M, seed=9)
    tr = solve_minco(start, end, q, T)
    np.testing.assert_allclose(tr.end_derivatives(0)[:-1], q, atol=1e-8)
    np.testing.assert_allclose(tr.evaluate(tr.total_duration, 1), end[1], atol=1e-7)
    left, right = tr.end_derivatives(4)[:-1], 24.0 * tr.coeffs[1:, 4]
    np.testing.assert_allclose(left, right, atol=1e-7 * np.abs(right).max())
    g = minco_gradient(tr)
    assert g.waypoints.shape == (M - 1, 3) and g.durations.shape == (M,)
    i = 500
    dq = np.zeros_like(q)
    dq[i, 1] = 1e-6
    fd = (solve_minco(start, end, q + dq, T).cost() - solve_minco(start, end, q - dq, T).cost()) / 2e-6
    assert g.waypoints[i, 1] == pytest.approx(fd, rel=1e-5)


def test_evaluation_picks_the_right_piece() -> None:
    start, end, q, T = _problem(4, d=2)
    tr = solve_minco(start, end, q, T)
    b = tr.breaks
    t = np.array([b[1] + 0.1, b[3] - 0.1])
    manual = np.array([basis(np.array(0.1), 0) @ tr.coeffs[1], basis(np.array(T[2] - 0.1), 0) @ tr.coeffs[2]])
    np.testing.assert_allclose(tr.evaluate(t), manual, atol=1e-12)
    assert tr.evaluate(np.zeros((2, 5))).shape == (2, 5, 2)


def test_time_allocation_respects_limits_and_optimum() -> None:
    pts = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 0.1]])
    T = allocate_durations(pts, max_speed=2.0, max_acceleration=1.0)
    np.testing.assert_allclose(T, [4.0 / 2.0 + 2.0, 2.0 * np.sqrt(0.1)])
    # one rest-to-rest piece: J = 720Δ²/T⁵, so J + ρT is minimal at T* = (3600Δ²/ρ)^(1/6)
    start, end = np.zeros((3, 1)), np.zeros((3, 1))
    end[0] = 2.0
    rho = 0.5
    tr = optimise_durations(start, end, np.zeros((0, 1)), [1.0], rho, iterations=60)
    assert tr.durations[0] == pytest.approx((3600 * 4 / rho) ** (1 / 6), rel=1e-6)


def test_duration_steps_decrease_the_objective() -> None:
    start, end, q, T = _problem(6, seed=4)
    rho = 10.0
    f0 = solve_minco(start, end, q, T).cost() + rho * T.sum()
    tr = optimise_durations(start, end, q, T, rho, iterations=5)
    assert tr.cost() + rho * tr.total_duration < f0
    assert isinstance(tr, MincoTrajectory) and np.all(tr.durations > 0)


def test_bad_inputs_are_refused() -> None:
    start, end, q, T = _problem(3)
    with pytest.raises(PlanningInputError, match="durations"):
        solve_minco(start, end, q, [1.0, 0.0, 1.0])
    with pytest.raises(PlanningInputError, match="waypoints"):
        solve_minco(start, end, q[:1], T)
    with pytest.raises(PlanningInputError, match="start"):
        solve_minco(start[:2], end, q, T)
    with pytest.raises(PlanningInputError, match="waypoints"):
        solve_minco(start, end, np.full_like(q, np.nan), T)
    with pytest.raises(PlanningInputError, match="time_weight"):
        optimise_durations(start, end, q, T, 0.0)


def test_plan_through_points_respects_the_limits() -> None:
    from aet_rt.planning.minco import peak_speed_and_acceleration, plan_through_points

    rng = np.random.default_rng(12)
    pts = np.cumsum(rng.normal(scale=1.0, size=(8, 3)), axis=0)
    for weight in (None, 50.0, 1e4):
        tr = plan_through_points(pts, max_speed=1.5, max_acceleration=2.0, time_weight=weight)
        np.testing.assert_allclose(tr.end_derivatives(0), pts[1:], atol=1e-9)
        v, a = peak_speed_and_acceleration(tr, samples_per_piece=400)
        assert v <= 1.5 * (1 + 1e-3) and a <= 2.0 * (1 + 1e-3)
        if weight == 1e4:  # a heavy time penalty wants to go faster: the limits bind
            assert max(v / 1.5, a / 2.0) > 0.99
