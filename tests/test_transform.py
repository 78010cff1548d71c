import numpy as np
import pytest
from hypothesis import given
from scipy.spatial.transform import Rotation

import hdtfusion as hf

from .strategies import transforms, unit_quaternions


@given(transforms(), transforms(), transforms())
def test_compose_is_associative(a, b, c):
    assert ((a @ b) @ c).allclose(a @ (b @ c), atol=1e-9)


@given(transforms())
def test_inverse_composes_to_identity(T):
    assert (T @ T.inverse()).allclose(hf.Transform.identity(), atol=1e-9)
    assert (T.inverse() @ T).allclose(hf.Transform.identity(), atol=1e-9)


@given(transforms(), transforms())
def test_apply_matches_composition(a, b):
    p = np.array([[0.3, -1.0, 2.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose((a @ b).apply(p), a.apply(b.apply(p)), atol=1e-9)


@given(unit_quaternions())
def test_quaternion_round_trip_matches_scipy(q):
    T = hf.Transform.from_quaternion(q)
    expected = Rotation.from_quat(q).as_matrix()
    np.testing.assert_allclose(T.rotation, expected, atol=1e-12)
    out = T.quat_xyzw
    assert out[3] >= 0
    # q and -q are the same rotation
    assert min(np.abs(out - q).max(), np.abs(out + q).max()) < 1e-9


@given(transforms())
def test_matrix_round_trip(T):
    assert hf.Transform.from_matrix(T.matrix).allclose(T, atol=1e-12)


def test_apply_single_point_and_shape_errors():
    T = hf.Transform(np.eye(3), [1, 2, 3])
    assert T.apply([0, 0, 0]).shape == (3,)
    with pytest.raises(hf.InputError, match=r"shape \(N, 3\), got \(2, 2\)"):
        T.apply(np.zeros((2, 2)))


def test_apply_keeps_unknown_points_and_refuses_infinite_or_absurd_ones():
    T = hf.Transform.from_quaternion([0.0, 0.0, np.sin(0.4), np.cos(0.4)], [1, 2, 3])
    out = T.apply([[np.nan, 1.0, 1.0], [1.0, 2.0, 3.0]])
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()
    with pytest.raises(hf.InputError, match=r"infinity at \(0,\)"):
        T.apply([np.inf, 0.0, 0.0])
    with pytest.raises(hf.InputError, match=r"within ±1e\+100.*at \(0, 2\)"):
        T.apply([[0.0, 0.0, 1e300]])  # rotated, it would overflow to inf


def test_rejects_improper_and_non_orthonormal_rotation():
    with pytest.raises(hf.InputError, match="proper rotation"):
        hf.Transform(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(hf.InputError, match="orthonormalize=True"):
        hf.Transform(np.eye(3) * 1.01, np.zeros(3))
    T = hf.Transform(np.eye(3) + 1e-3, np.zeros(3), orthonormalize=True)
    np.testing.assert_allclose(T.rotation.T @ T.rotation, np.eye(3), atol=1e-12)


def test_rejects_bad_shapes_and_nan():
    with pytest.raises(hf.InputError, match=r"`rotation` to have shape \(3, 3\), got \(4, 4\)"):
        hf.Transform(np.eye(4), np.zeros(3))
    with pytest.raises(hf.InputError, match="translation.*finite"):
        hf.Transform(np.eye(3), [0, np.nan, 0])
    with pytest.raises(hf.InputError, match="last row"):
        hf.Transform.from_matrix(np.ones((4, 4)))
    with pytest.raises(hf.InputError, match="non-zero quaternion"):
        hf.Transform.from_quaternion([0, 0, 0, 0])
    with pytest.raises(hf.InputError, match="numeric"):
        hf.Transform("abc", np.zeros(3))


def test_is_immutable():
    T = hf.Transform.identity()
    with pytest.raises(AttributeError):
        T.foo = 1
    with pytest.raises(ValueError):
        T.rotation[0, 0] = 2.0
    with pytest.raises(ValueError):
        T.translation[0] = 2.0


def test_pickle_round_trip():
    import pickle

    T = hf.Transform.from_quaternion([0.1, 0.2, 0.3, 0.9], [1, 2, 3])
    assert pickle.loads(pickle.dumps(T)) == T


def test_a_quaternion_of_any_scale_is_its_rotation_and_a_huge_matrix_is_refused_quietly():
    import warnings

    q = np.array([0.2, -0.1, 0.5, 0.8])
    want = hf.Transform.from_quaternion(q)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow warning on the way
        for scale in (1e-6, 1e300):  # (under 1e-12 it is refused, below)
            assert hf.Transform.from_quaternion(scale * q).allclose(want, atol=1e-12)
        with pytest.raises(hf.InputError, match="proper rotation"):
            hf.Transform(1e200 * np.eye(3), np.zeros(3))
    with pytest.raises(hf.InputError, match="non-zero quaternion"):
        hf.Transform.from_quaternion([1e-13, 0, 0, 0])
