"""The board's scalar stand-ins for scipy's Rotation give scipy's results bit for bit, and defer to it elsewhere."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy
from scipy.spatial.transform import Rotation

from aet_rt.devices.frames import quaternion_ned_frd_to_enu_flu
from aet_rt.sim import ned


def _scipy_euler(R: np.ndarray) -> tuple[float, float, float]:
    yaw, pitch, roll = Rotation.from_matrix(ned.attitude_to_ned(R)).as_euler("ZYX")
    return float(roll), float(pitch), float(yaw)


def _scipy_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = quaternion_ned_frd_to_enu_flu(q)
    out: np.ndarray = Rotation.from_quat([x, y, z, w]).as_matrix()
    return out


# ned.py repeats scipy 1.17's operations: bit for bit there; another scipy may round (or wrap ±π) its own way,
# and then the results need only be the same rotation's to ~1e-12.
MIRRORED = scipy.__version__.split(".")[:2] == ["1", "17"]


def _same(got: object, want: object, angles: bool = False) -> bool:
    a, b = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
    if MIRRORED:
        return a.tobytes() == b.tobytes()  # tells -0.0 from 0.0
    d = np.angle(np.exp(1j * (a - b))) if angles else a - b
    return bool(np.all(np.abs(d) <= 1e-12))


def _attitudes() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    out = list(Rotation.random(2000, random_state=3).as_matrix())
    out += [Rotation.from_rotvec(rng.normal(scale=[0.05, 0.05, 2.0])).as_matrix() for _ in range(2000)]  # flight
    out += [
        Rotation.from_euler("xyz", [a, b, c], degrees=True).as_matrix()
        for a in (0, 90, 180, -90)
        for b in (0, 45, 90, -90)  # ±90: gimbal lock, scipy's own path
        for c in (0, 30, 90, 180)
    ]
    out += [np.eye(3), np.array([[1.0, -0.0, 0.0], [0.0, 1.0, -0.0], [-0.0, 0.0, 1.0]])]
    # not orthonormal by more than scipy tolerates (its SVD path), or only just
    out += [out[k] + rng.normal(scale=10 ** rng.uniform(-16, -10), size=(3, 3)) for k in range(1000)]
    return out


def test_euler_ned_is_scipys_bit_for_bit() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal lock
        for R in _attitudes():
            assert _same(ned.euler_ned(R), _scipy_euler(R), angles=True), R


def test_euler_ned_takes_the_scalar_path_in_flight() -> None:
    R = Rotation.from_rotvec([0.05, -0.03, 1.2]).as_matrix()
    assert ned._clearly_orthonormal(ned.attitude_to_ned(R).ravel().tolist())
    assert not ned._clearly_orthonormal((ned.attitude_to_ned(R) * 1.001).ravel().tolist())


def test_attitude_from_quaternion_ned_is_scipys_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    quaternions = [rng.normal(size=4) * 10 ** rng.uniform(-3, 3) for _ in range(3000)]
    quaternions += [np.array(q, dtype=float) for q in ([1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, -1], [1, -0.0, 0, -0.0])]
    for q in quaternions:
        assert _same(ned.attitude_from_quaternion_ned(q), _scipy_matrix(q)), q


@pytest.mark.parametrize("q", [[0.0, 0.0, 0.0, 0.0], [float("nan"), 0.0, 0.0, 1.0]])
def test_attitude_from_quaternion_ned_refuses_no_direction(q: list[float]) -> None:
    with pytest.raises(ValueError):
        ned.attitude_from_quaternion_ned(np.array(q))
