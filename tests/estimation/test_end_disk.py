"""EndDiskFilter: follows the IMU at low frequency and the model in between, branch-free, gated, stale fallback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aet_rt.estimation import EndDiskFilter, EndDiskFilterConfig, EstimatorInputError, EstimatorTimeError
from aet_rt.kinematics.so3 import angle_between, gravity_in_disk, rot_x, rot_y

DT = 2e-3  # the 500 Hz shape-estimation loop


def disk_u(t: float) -> np.ndarray:
    """True gravity direction in a swinging end disk (hanging arm: gravity along −z of the disk, tilted)."""
    pitch = 0.4 * math.sin(2 * math.pi * 0.5 * t)
    roll = math.pi + 0.3 * math.sin(2 * math.pi * 0.3 * t)  # the arm hangs: roll near 180°
    out: np.ndarray = gravity_in_disk(np.asarray(pitch), np.asarray(roll))
    return out


MODEL_BIAS = rot_x(math.radians(4.0)) @ rot_y(math.radians(-3.0))  # tendon slack, friction: a few degrees off


def model_u(t: float) -> np.ndarray:
    out: np.ndarray = MODEL_BIAS @ disk_u(t)
    return out


def pitch_roll_of(u: np.ndarray) -> tuple[float, float]:
    return math.asin(-u[0]), math.atan2(u[1], u[2])


def run(
    seconds: float, imu_period: float = 0.01, imu_noise: float = 0.005, seed: int = 0, imu_until: float = math.inf
) -> tuple[EndDiskFilter, list[float]]:
    rng = np.random.default_rng(seed)
    f = EndDiskFilter()
    errors = []
    next_imu = 0.0
    for k in range(int(seconds / DT)):
        t = k * DT
        f.predict(t, model_u(t))
        if t >= next_imu and t < imu_until:
            p, r = pitch_roll_of(disk_u(t))
            f.update_imu(t, p + rng.normal(0, imu_noise), r + rng.normal(0, imu_noise))
            next_imu += imu_period
        errors.append(math.degrees(float(angle_between(f.u, disk_u(t)))))
    return f, errors


def test_follows_the_imu_not_the_biased_model() -> None:
    f, errors = run(4.0)
    model_error = math.degrees(float(angle_between(model_u(4.0), disk_u(4.0))))
    assert model_error > 4.0
    assert np.mean(errors[-500:]) < 1.0
    assert f.stats.imu_accepted == pytest.approx(400, abs=2) and f.stats.imu_rejected == 0
    assert f.source == "imu+model" and not f.imu_stale


def test_between_slow_imu_samples_the_model_carries_the_motion() -> None:
    _, with_model = run(4.0, imu_period=0.05)  # a 20 Hz IMU (9600 baud)
    assert np.mean(with_model[-1000:]) < 1.5


def test_rates_propagate_the_direction() -> None:
    f = EndDiskFilter(EndDiskFilterConfig(stale_after=1.0), u0=(0.0, 0.0, 1.0))
    f.predict(0.0, (0.0, 0.0, 1.0))
    omega = np.array([0.5, 0.0, 0.0])  # the disk rolls at 0.5 rad/s, model frozen at the start direction
    f.update_imu(0.0, 0.0, 0.0)
    for k in range(1, 251):
        f.predict(k * DT, (0.0, 0.0, 1.0), rate=omega)
    # after 0.5 s: rolled by 0.25 rad; the weak model pull (2 s) drags it back by a little only
    expected = rot_x(0.25).T @ np.array([0.0, 0.0, 1.0])
    assert math.degrees(float(angle_between(f.u, expected))) < 2.0
    assert math.degrees(float(angle_between(f.u, (0, 0, 1.0)))) > 12.0


def test_stale_imu_falls_back_to_the_model_and_says_so() -> None:
    f, _ = run(3.0, imu_until=1.5)
    assert f.imu_stale and f.source == "model"
    assert f.stats.stale_episodes == 1
    assert math.degrees(float(angle_between(f.u, model_u(3.0 - DT)))) < 0.5  # converged to the model
    # when the IMU comes back the filter leaves the model again
    rng = np.random.default_rng(1)
    for k in range(1500, 2500):
        t = k * DT
        f.predict(t, model_u(t))
        if k % 5 == 0:
            p, r = pitch_roll_of(disk_u(t))
            f.update_imu(t, p + rng.normal(0, 0.005), r + rng.normal(0, 0.005))
    assert not f.imu_stale
    assert math.degrees(float(angle_between(f.u, disk_u(2499 * DT)))) < 1.0


def test_outliers_are_gated_and_persistent_disagreement_reacquires() -> None:
    f, _ = run(1.0)
    t = 1.0
    f.predict(t, model_u(t))
    assert not f.update_imu(t, 1.2, 0.0)  # 70° off: a knock on the disk
    assert f.stats.imu_rejected == 1
    cfg = f.config
    for k in range(1, cfg.reacquire_after + 1):
        f.predict(t + k * DT, model_u(t))
        f.update_imu(t + k * DT, 1.2, 0.0)
    assert f.stats.reacquisitions == 1
    assert math.degrees(float(angle_between(f.u, gravity_in_disk(np.asarray(1.2), np.asarray(0.0))))) < 0.5


def test_the_other_euler_branch_is_the_same_measurement() -> None:
    a, b = EndDiskFilter(), EndDiskFilter()
    u = disk_u(0.3)
    for f in (a, b):
        f.predict(0.0, u)
    p, r = pitch_roll_of(u)
    a.update_imu(0.01, p, r)
    b.update_imu(0.01, math.pi - p, r + math.pi)  # same attitude, other ZYX branch
    assert np.allclose(a.u, b.u, atol=1e-12)
    pa, ra = a.pitch_roll
    assert abs(pa) <= math.pi / 2 and gravity_in_disk(np.asarray(pa), np.asarray(ra)) == pytest.approx(a.u)


def test_bad_inputs_raise_typed_errors() -> None:
    f = EndDiskFilter()
    f.predict(1.0, (0, 0, -1))
    with pytest.raises(EstimatorInputError) as err:
        f.predict(1.1, (0, 0, -3))
    assert err.value.argument == "u_model"
    with pytest.raises(EstimatorInputError):
        f.predict(1.1, (0, 0, -1), rate=(0, math.nan, 0))
    with pytest.raises(EstimatorInputError) as err:
        f.update_imu(1.1, math.nan, 0.0)
    assert err.value.argument == "pitch"
    with pytest.raises(EstimatorTimeError):
        f.predict(0.5, (0, 0, -1))
    with pytest.raises(EstimatorInputError):
        EndDiskFilter(EndDiskFilterConfig(), u0=(0, 0, 0))
