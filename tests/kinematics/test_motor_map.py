"""Motor map D <-> w: the ideal eq. (3), round trips, the authors' logged solver, the streaming filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from aet_rt.config.calibration import LOG_CONVENTIONS, ArmCalibration, MotorCalibration, SectionCalibration
from aet_rt.kinematics.calibration_errors import KinematicsInputError
from aet_rt.kinematics.logs import load_log
from aet_rt.kinematics.motor_map import MotorMap, MotorMapFilter, compensate_motors, gain_matrix
from aet_rt.kinematics.shape import ArmConfiguration
from tests.external import authors_file

R = 0.025


def random_shapes(n: int, seed: int = 1) -> ArmConfiguration:
    rng = np.random.default_rng(seed)
    return ArmConfiguration.from_alpha_beta(rng.uniform(0, 2.0, (n, 3)), rng.uniform(-np.pi, np.pi, (n, 3)))


def test_ideal_map_is_eq3_cumulative() -> None:
    shapes = random_shapes(200)
    D = MotorMap.from_calibration(ArmCalibration(), R).motors_from_shape(shapes)
    expected = -R * np.cumsum(shapes.w, axis=-2).reshape(-1, 6) * 1e3  # D_i = −r Σ_{j≤i} w_j, mm
    np.testing.assert_allclose(D, expected, atol=1e-12)
    # per section: α_i = |D_i − D_{i−1}| / r (eq. 3)
    own = np.diff(np.concatenate([np.zeros((200, 1, 2)), D.reshape(-1, 3, 2)], axis=1), axis=1)
    np.testing.assert_allclose(np.hypot(own[..., 0], own[..., 1]) * 1e-3 / R, shapes.alpha, atol=1e-12)


def test_gain_matrix_is_block_lower_bidiagonal() -> None:
    G = gain_matrix(LOG_CONVENTIONS, R)
    assert np.all(G[0:2, 2:] == 0) and np.all(G[2:4, 4:] == 0) and np.all(G[4:6, 0:2] == 0)
    assert np.all(G[2:4, 0:2] != 0) or np.any(G[2:4, 0:2] != 0)


def _odd_calibration() -> ArmCalibration:
    def sec(angle: float, r: tuple[float, float], c: tuple[float, float], sign: int) -> SectionCalibration:
        return SectionCalibration(
            motors=(
                MotorCalibration(effective_radius_mm=r[0], coupling=c[0], offset_mm=0.3),
                MotorCalibration(sign=sign, effective_radius_mm=r[1], coupling=c[1], offset_mm=-0.2),  # type: ignore[arg-type]
            ),
            motor_axes_deg=angle,
        )

    return ArmCalibration(
        sections=(sec(-80, (22, 27), (1, 1), -1), sec(15, (24, 26), (0.8, 0.9), 1), sec(95, (20, 21), (0.6, 0.7), -1)),
        base_yaw_deg=12.0,
    )


@pytest.mark.parametrize("cal", [ArmCalibration(), LOG_CONVENTIONS, _odd_calibration()])
def test_round_trip_shape_motors_shape(cal: ArmCalibration) -> None:
    mm = MotorMap.from_calibration(cal, (0.024, 0.025, 0.021))
    shapes = random_shapes(300, seed=3)
    back = mm.shape_from_motors(mm.motors_from_shape(shapes))
    np.testing.assert_allclose(back.w, shapes.w, atol=1e-12)
    one = mm.shape_from_motors(mm.motors_from_shape(ArmConfiguration(shapes.w[0])))
    np.testing.assert_allclose(one.w, shapes.w[0], atol=1e-12)


def test_authors_logged_alpha_beta_reproduced_from_lengths() -> None:
    """Their (α, β) columns are our map with per-section gains and couplings (KINEMATICS.md §3)."""
    log = load_log(authors_file("7-"))
    assert log.authors_alpha_beta_deg is not None
    ab = np.radians(log.authors_alpha_beta_deg)
    # our β is theirs − 180° (their β_eq6 = β_log − 90°, our base turned 90° from theirs)
    target = ArmConfiguration.from_alpha_beta(ab[..., 0], ab[..., 1] - np.pi).w

    def cal_of(x: np.ndarray) -> ArmCalibration:
        secs = []
        for i, sec in enumerate(LOG_CONVENTIONS.sections):
            c = 1.0 if i == 0 else x[3 + i - 1]
            m = tuple(mc.model_copy(update={"effective_radius_mm": x[i], "coupling": c}) for mc in sec.motors)
            secs.append(sec.model_copy(update={"motors": m}))
        return LOG_CONVENTIONS.model_copy(update={"sections": tuple(secs)})

    # where their α is below 0.1° their logged β is arbitrary (one such sample, α = 0.03°): judge the rest
    ok = np.repeat((ab[..., 0] > np.radians(0.1)).ravel(), 2)

    def res(x: np.ndarray) -> np.ndarray:
        return (MotorMap.from_calibration(cal_of(x), R).shape_from_motors(log.D_mm).w - target).ravel()[ok]

    fit = least_squares(res, [24.0, 24.0, 24.0, 1.0, 1.0])
    resid = np.degrees(np.abs(fit.fun)).max()
    assert resid < 0.003
    gains = 1000.0 / fit.x[:3]
    np.testing.assert_allclose(gains, [42.0, 41.6, 48.0], atol=0.06)
    np.testing.assert_allclose(fit.x[3:], [0.875, 0.625], atol=0.002)
    # with the wrong column conventions (literal eq. 3) no gains fit
    def res_ideal(x: np.ndarray) -> np.ndarray:
        cal = ArmCalibration(sections=tuple(SectionCalibration() for _ in range(3)))  # type: ignore[arg-type]
        return (MotorMap.from_calibration(cal, x[0] * 1e-3).shape_from_motors(log.D_mm).w - target).ravel()

    assert np.degrees(np.abs(least_squares(res_ideal, [24.0]).fun)).max() > 10.0


def _with_dynamics(play_mm: float, lag_s: float) -> ArmCalibration:
    upd = {"deadband_mm": play_mm, "lag_s": lag_s}
    secs = tuple(
        s.model_copy(update={"motors": tuple(m.model_copy(update=upd) for m in s.motors)})
        for s in LOG_CONVENTIONS.sections
    )
    return LOG_CONVENTIONS.model_copy(update={"sections": secs})


def test_filter_without_dynamics_is_the_map() -> None:
    f = MotorMapFilter(LOG_CONVENTIONS, R)
    mm = MotorMap.from_calibration(LOG_CONVENTIONS, R)
    D = np.array([3.0, -2.0, 1.0, 5.0, -4.0, 0.5])
    f.update(np.zeros(6), 0.0)
    np.testing.assert_allclose(f.update(D, 0.002).w, mm.shape_from_motors(D).w)


def test_backlash_holds_output_until_play_taken_up() -> None:
    t = np.arange(0, 4, 0.002)
    tri = 10.0 * (1 - np.abs((t % 2.0) - 1.0))  # 0 → 10 → 0 mm triangle, period 2 s
    D = np.zeros((t.size, 6))
    D[:, 0] = tri
    eff = compensate_motors(_with_dynamics(2.0, 0.0), D, t)[:, 0]
    peak = np.argmax(tri[: t.size // 2])
    assert eff[peak] == pytest.approx(9.0, abs=1e-9)  # lags by half the play while rising
    after = peak + 100  # input fell by 1 mm: still inside the play, output held
    assert eff[after] == pytest.approx(9.0, abs=1e-9)
    assert tri[after] < 9.0 + 1e-9


def test_lag_step_response_and_stream_equals_batch() -> None:
    cal = _with_dynamics(1.0, 0.2)
    t = np.arange(0, 1.0, 0.002)
    D = np.zeros((t.size, 6))
    D[1:, 3] = 10.0
    batch = compensate_motors(cal, D, t)
    k = np.searchsorted(t, 0.2)  # k updates of dt since the step: exact first-order discretisation
    assert batch[k, 3] == pytest.approx(9.5 * (1 - np.exp(-t[k] / 0.2)), rel=1e-9)  # play 1 mm: target 9.5
    f = MotorMapFilter(cal, R)
    mm = MotorMap.from_calibration(cal, R)
    prev = t[0]
    stream = []
    for k in range(t.size):
        stream.append(f.update(D[k], t[k] - prev).w)
        prev = t[k]
    np.testing.assert_allclose(np.array(stream), mm.shape_from_motors(batch).w, atol=1e-12)


@pytest.mark.parametrize(
    "bad",
    [np.zeros(5), np.zeros((4, 7)), np.array([0, 0, np.nan, 0, 0, 0]), np.zeros((2, 3, 6)), "abc"],
)
def test_bad_motor_inputs_raise_typed_errors(bad: object) -> None:
    mm = MotorMap.from_calibration(LOG_CONVENTIONS, R)
    with pytest.raises(KinematicsInputError):
        mm.shape_from_motors(bad)


def test_bad_filter_inputs() -> None:
    f = MotorMapFilter(LOG_CONVENTIONS, R)
    with pytest.raises(KinematicsInputError, match="dt"):
        f.update(np.zeros(6), -0.1)
    with pytest.raises(KinematicsInputError):
        f.update(np.zeros((2, 6)), 0.01)
    with pytest.raises(KinematicsInputError, match="radii"):
        MotorMap.from_calibration(LOG_CONVENTIONS, (0.02, -0.01, 0.02))
    with pytest.raises(KinematicsInputError):
        MotorMap.from_calibration(LOG_CONVENTIONS, R).motors_from_shape(ArmConfiguration(np.full((3, 2), np.nan)))
    with pytest.raises(KinematicsInputError, match="t_s"):
        compensate_motors(_with_dynamics(1.0, 0.0), np.zeros((3, 6)), np.array([0.0, 0.2, 0.1]))


def test_imu_alignment_delays_the_encoder_columns() -> None:
    from aet_rt.kinematics.motor_map import shape_from_log

    cal = LOG_CONVENTIONS.model_copy(update={"imu_delay_s": 0.05})
    t = np.arange(0, 1, 0.01)
    D = np.zeros((t.size, 6))
    D[:, 0] = 10.0 * t  # 10 mm/s ramp
    late = shape_from_log(cal, R, D, t)
    now = shape_from_log(cal, R, D, t, align=False)
    mm = MotorMap.from_calibration(cal, R)
    np.testing.assert_allclose(mm.motors_from_shape(late)[50:, 0], 10.0 * (t[50:] - 0.05), atol=1e-9)
    np.testing.assert_allclose(mm.motors_from_shape(now)[:, 0], D[:, 0], atol=1e-9)
