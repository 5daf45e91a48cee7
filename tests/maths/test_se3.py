"""SE3 against homogeneous 4x4 matrices and MuJoCo's pose routines (mju_mulPose, mju_negPose)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.maths.se3 import SE3

unit = st.floats(-1.0, 1.0, allow_nan=False)
quats = (
    st.tuples(unit, unit, unit, unit)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)
vec3 = st.tuples(*(st.floats(-5.0, 5.0),) * 3).map(np.array)
poses = st.builds(SE3.from_quat, quats, vec3)
SETTINGS = settings(max_examples=200, deadline=None)


@SETTINGS
@given(a=poses, b=poses)
def test_compose_is_the_matrix_product_and_mju_mulpose(a: SE3, b: SE3) -> None:
    """(a @ b) is a.as_matrix() @ b.as_matrix(), and mju_mulPose of the same poses."""
    np.testing.assert_allclose((a @ b).as_matrix(), a.as_matrix() @ b.as_matrix(), atol=1e-12)
    p, q = np.zeros(3), np.zeros(4)
    mujoco.mju_mulPose(p, q, a.p, a.quat(), b.p, b.quat())
    ab = a.compose(b)
    np.testing.assert_allclose(ab.p, p, atol=1e-12)
    np.testing.assert_allclose(ab.R, SE3.from_quat(q, p).R, atol=1e-12)


@SETTINGS
@given(a=poses)
def test_inverse_undoes_the_pose(a: SE3) -> None:
    """a.inverse() is the matrix inverse and mju_negPose; a @ a^-1 is the identity."""
    np.testing.assert_allclose(a.inverse().as_matrix(), np.linalg.inv(a.as_matrix()), atol=1e-12)
    p, q = np.zeros(3), np.zeros(4)
    mujoco.mju_negPose(p, q, a.p, a.quat())
    np.testing.assert_allclose(a.inverse().p, p, atol=1e-12)
    np.testing.assert_allclose((a @ a.inverse()).as_matrix(), np.eye(4), atol=1e-12)


@SETTINGS
@given(a=poses, x=vec3, y=vec3)
def test_apply_maps_points_and_rotate_maps_directions(a: SE3, x: np.ndarray, y: np.ndarray) -> None:
    """apply is R x + p for one point or a stack of points; rotate leaves out p."""
    np.testing.assert_allclose(a.apply(x), (a.as_matrix() @ np.append(x, 1.0))[:3], atol=1e-12)
    np.testing.assert_allclose(a.apply(np.stack([x, y])), [a.apply(x), a.apply(y)], atol=1e-12)
    np.testing.assert_allclose(a.rotate(x), a.R @ x, atol=1e-15)
    np.testing.assert_allclose(a.rotate(np.stack([x, y])), [a.R @ x, a.R @ y], atol=1e-12)
    np.testing.assert_allclose(a.inverse().apply(a.apply(x)), x, atol=1e-11)


@SETTINGS
@given(q=quats, p=vec3)
def test_quaternion_round_trip(q: np.ndarray, p: np.ndarray) -> None:
    """from_quat then quat() gives +/-q (w >= 0) and p; from_matrix(as_matrix()) is lossless."""
    T = SE3.from_quat(q, p)
    assert T.quat()[0] >= 0.0
    assert min(np.abs(T.quat() - q).max(), np.abs(T.quat() + q).max()) < 1e-14  # q ~ -q
    np.testing.assert_array_equal(T.p, p)
    back = SE3.from_matrix(T.as_matrix())
    np.testing.assert_array_equal(back.R, T.R)
    np.testing.assert_array_equal(back.p, T.p)


def test_identity_and_frozen() -> None:
    """identity() changes nothing; an SE3 cannot be reassigned."""
    T = SE3.from_quat([0.0, 1.0, 0.0, 0.0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal((SE3.identity() @ T).as_matrix(), T.as_matrix())
    with pytest.raises(AttributeError):
        T.p = np.zeros(3)  # type: ignore[misc]


def test_bad_shapes_are_refused() -> None:
    """A (3,)-rotation or a (4,)-position is a ValueError stating both shapes."""
    with pytest.raises(ValueError, match=r"\(3, 3\).*\(3,\)"):
        SE3(np.eye(3), np.zeros(4))
    with pytest.raises(ValueError, match="from_matrix"):
        SE3.from_matrix(np.eye(3))


def test_of_float_arrays_is_the_checked_pose_sharing_the_arrays():
    """SE3.of_float_arrays gives the pose SE3() gives, on the very arrays passed (views of
    a kernel's block stay views), and composes like it."""
    block = np.arange(12, dtype=float).reshape(3, 4) / 7.0
    R, p = block[:, :3], block[:, 3]
    fast, checked = SE3.of_float_arrays(R, p), SE3(R, p)
    assert fast.R is R and fast.p is p
    np.testing.assert_array_equal(fast.as_matrix(), checked.as_matrix())
    other = SE3(np.eye(3)[[1, 2, 0]], np.array([0.1, -0.2, 0.3]))
    np.testing.assert_array_equal((fast @ other).as_matrix(), (checked @ other).as_matrix())
