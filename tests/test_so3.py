"""The quaternion kernels: the scalar ones behind the cluster buffer, and the array conversions."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion import _so3
from hdtfusion.rotations import matrix_from_quat_xyzw, project_to_so3, quat_xyzw_from_matrix

from .strategies import unit_quaternions


@given(unit_quaternions(), unit_quaternions(), st.floats(0.0, 25.0), st.floats(-7.0, 0.0))
def test_blend_is_the_svd_projection_of_the_weighted_average(p, q, W, log_scale):
    # half of the cases: q close to p, at scales down to 1e-7 (the usual case in a cluster)
    if log_scale > -3.5:
        q = p + (q - p) * 10**log_scale
        q = q / np.linalg.norm(q)
    Rp, Rq = matrix_from_quat_xyzw(p), matrix_from_quat_xyzw(q)
    expected = project_to_so3((Rq + W * Rp) / (1 + W))
    got = matrix_from_quat_xyzw(np.array(_so3.blend(tuple(p), tuple(q), W)))
    if abs(float(np.dot(p, q))) < 1e-6 and W == 1.0:
        return  # exactly opposite half-way blend: the projection is not unique
    # 1e-8: a component of a few 1e-9 (a rotation a few nrad from a 90-degree one) is lost to rounding
    np.testing.assert_allclose(got, expected, atol=1e-8)


@given(unit_quaternions())
def test_quaternion_conversions_round_trip_and_agree_with_scipy(q):
    from scipy.spatial.transform import Rotation

    R = matrix_from_quat_xyzw(q)
    mine = quat_xyzw_from_matrix(R)
    assert mine[3] >= 0
    ref = Rotation.from_matrix(R).as_quat()
    np.testing.assert_allclose(mine, ref if ref[3] >= 0 else -ref, atol=1e-12)
    np.testing.assert_allclose(matrix_from_quat_xyzw(mine), R, atol=1e-12)


@given(unit_quaternions(), unit_quaternions())
def test_relative_and_angle(a, b):
    rel = _so3.relative(tuple(a), tuple(b))
    assert rel[3] >= 0
    expected = 2 * math.acos(min(1.0, abs(float(np.dot(a, b)))))
    assert _so3.angle_of(rel) == pytest.approx(expected, abs=1e-6)


def test_blend_of_equal_rotations_and_zero_weight():
    p = (0.0, 0.0, math.sin(0.3), math.cos(0.3))
    assert _so3.blend(p, p, 3.0) == p
    q = (0.0, math.sin(0.1), 0.0, math.cos(0.1))
    np.testing.assert_allclose(_so3.blend(p, q, 0.0), q, atol=1e-12)  # W = 0: the new rotation


def test_quaternions_of_any_scale_give_their_rotation_and_a_zero_one_is_refused():
    """Normalised from the order of 1: 1e-200 and 1e300 of a unit quaternion are that rotation (a
    plain norm underflows or overflows to NaN there); zero, NaN and inf are no rotation."""
    q = np.array([0.1, -0.5, 0.3, 0.8]) / np.linalg.norm([0.1, -0.5, 0.3, 0.8])
    want = matrix_from_quat_xyzw(q)
    for scale in (1e-200, 1e300):
        np.testing.assert_allclose(matrix_from_quat_xyzw(scale * q), want, atol=1e-12)
    with pytest.raises(hf.InputError, match=r"quaternion at \(1,\) is zero"):
        matrix_from_quat_xyzw(np.stack([q, np.zeros(4)]))
    for bad in (np.nan, np.inf):
        with pytest.raises(hf.InputError, match="finite"):
            matrix_from_quat_xyzw([0.0, 0.0, bad, 1.0])


def test_the_angle_of_a_matrix_that_is_no_rotation_is_refused_and_of_an_unknown_one_is_nan():
    from hdtfusion.rotations import rotation_angle

    assert np.isnan(rotation_angle(np.full((3, 3), np.nan), np.eye(3)))
    with pytest.raises(hf.InputError, match=r"`rotation_b` to hold rotations; entry \(1, 1\)"):
        rotation_angle(np.eye(3), np.diag([1.0, 1e300, 1.0]))
