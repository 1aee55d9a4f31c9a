"""Frame conversions at the MAVLink edge: known attitudes, vectors, round trips, against scipy's rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from aet_rt.devices import frames

S = math.sqrt(0.5)


def _wxyz(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    q = np.array([w, x, y, z])
    return -q if q[0] < 0 else q


def test_level_facing_north_is_yaw_90_in_enu() -> None:
    # NED identity: nose north, level. In ENU/FLU the nose (x) points along +y (north): yaw +90° about up.
    q = frames.quaternion_ned_frd_to_enu_flu([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(q, [S, 0.0, 0.0, S], atol=1e-12)


def test_level_facing_east_is_identity_in_enu() -> None:
    q = frames.quaternion_ned_frd_to_enu_flu([S, 0.0, 0.0, S])  # yaw +90° in NED: nose east
    np.testing.assert_allclose(q, [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_nose_up_pitch_stays_nose_up() -> None:
    # NED pitch +30° (nose up) facing east: FLU nose must point up-east, i.e. world +x and +z.
    q_ned = _wxyz(Rotation.from_euler("ZYX", [math.pi / 2, math.radians(30), 0.0]))
    q = frames.quaternion_ned_frd_to_enu_flu(q_ned)
    nose = frames.rotate(q, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(nose, [math.cos(math.radians(30)), 0.0, math.sin(math.radians(30))], atol=1e-12)


def test_right_roll_lowers_the_right_side() -> None:
    # NED roll +20° (right wing down), facing north: FLU left wing (+y body) points up and west... check by rotation.
    q = frames.euler_ned_to_quaternion_enu_flu(math.radians(20), 0.0, 0.0)
    left = frames.rotate(q, [0.0, 1.0, 0.0])
    # facing north, the left wing points west (−x ENU) and rises with a right roll
    np.testing.assert_allclose(left, [-math.cos(math.radians(20)), 0.0, math.sin(math.radians(20))], atol=1e-12)


def test_vectors() -> None:
    np.testing.assert_allclose(frames.ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_allclose(frames.frd_to_flu([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    # gravity's reaction at rest: FRD specific force (0, 0, −g) reads +g up in FLU
    np.testing.assert_allclose(frames.frd_to_flu([0.0, 0.0, -9.81]), [0.0, 0.0, 9.81])
    assert frames.yaw_ned_to_enu(0.0) == pytest.approx(math.pi / 2)
    assert frames.yaw_ned_to_enu(math.pi / 2) == pytest.approx(0.0)
    assert frames.yaw_ned_to_enu(-math.pi / 2) == pytest.approx(math.pi)


def test_bad_shapes_and_zero_quaternion_are_refused() -> None:
    with pytest.raises(ValueError):
        frames.ned_to_enu([1.0, 2.0])
    with pytest.raises(ValueError):
        frames.quaternion_ned_frd_to_enu_flu([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        frames.quaternion_ned_frd_to_enu_flu([math.nan, 0.0, 0.0, 0.0])


unit = st.floats(-1.0, 1.0, allow_nan=False)


@given(st.tuples(unit, unit, unit, unit).filter(lambda q: sum(c * c for c in q) > 1e-3))
def test_quaternion_conversion_matches_the_matrix_form_and_round_trips(q: tuple[float, ...]) -> None:
    q_enu = frames.quaternion_ned_frd_to_enu_flu(q)
    qn = np.array(q) / np.linalg.norm(q)
    r_ned = Rotation.from_quat([qn[1], qn[2], qn[3], qn[0]]).as_matrix()
    expected = frames.NED_TO_ENU @ r_ned @ frames.FRD_TO_FLU
    got = Rotation.from_quat([q_enu[1], q_enu[2], q_enu[3], q_enu[0]]).as_matrix()
    np.testing.assert_allclose(got, expected, atol=1e-9)
    back = frames.quaternion_enu_flu_to_ned_frd(q_enu)
    assert abs(abs(float(np.dot(back, qn))) - 1.0) < 1e-9


@given(st.tuples(unit, unit, unit), st.tuples(unit, unit, unit, unit).filter(lambda q: sum(c * c for c in q) > 1e-3))
def test_body_vector_maps_to_the_same_world_vector_in_both_frames(v: tuple[float, ...], q: tuple[float, ...]) -> None:
    world_ned = frames.rotate(q, v)  # FRD body vector expressed in NED
    q_enu = frames.quaternion_ned_frd_to_enu_flu(q)
    world_enu = frames.rotate(q_enu, frames.frd_to_flu(v))
    np.testing.assert_allclose(world_enu, frames.ned_to_enu(world_ned), atol=1e-9)
