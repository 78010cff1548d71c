import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import hdtfusion as hf

from .strategies import point_clouds, transforms


@given(point_clouds(), transforms())
def test_recovers_rigid_transform_exactly(m, T):
    fit = hf.kabsch(m, T.apply(m))
    assert fit.transform.allclose(T, atol=1e-8)
    assert fit.rms < 1e-8
    assert fit.scale == 1.0
    assert fit.n_points == len(m)


@given(point_clouds(), transforms(), st.floats(0.2, 5.0))
def test_recovers_similarity_with_scale(m, T, s):
    r = s * (m @ T.rotation.T) + T.translation
    fit = hf.kabsch(m, r, with_scale=True)
    assert fit.scale == pytest.approx(s, rel=1e-9)
    assert fit.transform.allclose(T, atol=1e-7)


@given(point_clouds(), transforms(), st.integers(0, 2**32 - 1))
def test_invariant_to_point_order(m, T, seed):
    rng = np.random.default_rng([seed, 1])
    r = T.apply(m) + rng.normal(scale=0.05, size=m.shape)
    perm = rng.permutation(len(m))
    a, b = hf.kabsch(m, r), hf.kabsch(m[perm], r[perm])
    assert a.transform.allclose(b.transform, atol=1e-9)
    assert a.rms == pytest.approx(b.rms, rel=1e-9)


@given(point_clouds(), transforms())
def test_equivariant_under_a_change_of_reference_frame(m, T):
    rng = np.random.default_rng(0)
    r = T.apply(m) + rng.normal(scale=0.05, size=m.shape)
    G = hf.Transform.from_quaternion([0.3, -0.2, 0.5, 0.7], [1, -2, 3])
    a, b = hf.kabsch(m, r), hf.kabsch(m, G.apply(r))
    assert (G @ a.transform).allclose(b.transform, atol=1e-8)


@settings(max_examples=50)
@given(point_clouds(min_points=5), transforms(), st.integers(0, 2**32 - 1))
def test_matches_scipy_on_noisy_data(m, T, seed):
    rng = np.random.default_rng([seed, 1])  # a stream independent of the cloud's
    r = T.apply(m) + rng.normal(scale=0.1, size=m.shape)
    w = rng.uniform(0.1, 2.0, size=len(m))
    fit = hf.kabsch(m, r, weights=w)
    cm, cr = np.average(m, axis=0, weights=w), np.average(r, axis=0, weights=w)
    rot, _ = Rotation.align_vectors(r - cr, m - cm, weights=w)
    np.testing.assert_allclose(fit.transform.rotation, rot.as_matrix(), atol=1e-8)

    # optimality: no small perturbation of the answer lowers the loss
    def loss(R, t):
        return float(w @ ((r - (m @ R.T + t)) ** 2).sum(axis=1))

    best = loss(fit.transform.rotation, fit.transform.translation)
    for _ in range(5):
        dq = Rotation.from_rotvec(rng.normal(scale=1e-3, size=3)).as_matrix()
        assert loss(dq @ fit.transform.rotation, fit.transform.translation + rng.normal(scale=1e-3, size=3)) >= best
    assert fit.rms == pytest.approx(np.sqrt(best / w.sum()), rel=1e-9)


def test_reflection_gives_proper_rotation():
    rng = np.random.default_rng(3)
    m = rng.normal(size=(10, 3))
    r = m * np.array([1.0, 1.0, -1.0])  # a mirror image: the best orthogonal fit is a reflection
    fit = hf.kabsch(m, r)
    R = fit.transform.rotation
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)

    # it is the best proper rotation: compare with a brute-force search over scipy rotations
    def loss(R):
        c = r.mean(0) - R @ m.mean(0)
        return ((r - (m @ R.T + c)) ** 2).sum()

    trials = Rotation.random(20000, random_state=1).as_matrix()
    assert loss(R) <= min(loss(Q) for Q in trials) + 1e-9


def test_nan_rows_are_dropped_pairwise():
    rng = np.random.default_rng(4)
    m = rng.normal(size=(8, 3))
    T = hf.Transform.from_quaternion([0, 0.6, 0, 0.8], [1, 2, 3])
    r = T.apply(m)
    m2, r2 = m.copy(), r.copy()
    m2[1, 0] = np.nan
    r2[5] = np.nan
    fit = hf.kabsch(m2, r2)
    assert fit.n_points == 6
    assert fit.transform.allclose(T, atol=1e-9)


def test_zero_weight_rows_are_ignored():
    rng = np.random.default_rng(5)
    m = rng.normal(size=(6, 3))
    r = m.copy()
    r[0] += 100.0  # an outlier with zero weight
    fit = hf.kabsch(m, r, weights=[0, 1, 1, 1, 1, 1])
    assert fit.n_points == 5
    assert fit.transform.allclose(hf.Transform.identity(), atol=1e-9)


@pytest.mark.parametrize(
    ("moving", "reference", "weights", "error", "match"),
    [
        (np.zeros((4, 2)), np.zeros((4, 2)), None, hf.InputError, r"shape \(N, 3\), got \(4, 2\)"),
        (np.zeros((4, 3)), np.zeros((5, 3)), None, hf.InputError, "same shape"),
        (np.full((4, 3), np.inf), np.zeros((4, 3)), None, hf.InputError, "infinity"),
        # coordinates whose squares overflow the cross-covariance (no SVD converged on it)
        (np.eye(4, 3) * 1e200, np.eye(4, 3), None, hf.InputError, r"`moving` within ±1e\+100 \(metres\)"),
        (np.eye(4, 3), np.eye(4, 3) - 1e300, None, hf.InputError, r"`reference` within .* found -1e\+300"),
        (np.eye(3)[:2], np.eye(3)[:2], None, hf.DegenerateAlignmentError, "at least 3"),
        (np.eye(3), np.eye(3), [1, -1, 1], hf.InputError, "weights"),
        (np.eye(3), np.eye(3), [1, 1], hf.InputError, r"weights.*shape"),
        (
            np.outer(np.arange(5), [1, 2, 3]),
            np.outer(np.arange(5), [1, 2, 3]),
            None,
            hf.DegenerateAlignmentError,
            "collinear",
        ),
        (np.ones((5, 3)), np.ones((5, 3)), None, hf.DegenerateAlignmentError, "coincident"),
    ],
)
def test_bad_input(moving, reference, weights, error, match):
    with pytest.raises(error, match=match):
        hf.kabsch(moving, reference, weights=weights)


def test_degenerate_error_is_a_value_error():
    assert issubclass(hf.DegenerateAlignmentError, ValueError)
    assert issubclass(hf.DegenerateAlignmentError, hf.HdtfusionError)


def test_batch_kernel_matches_single():
    from hdtfusion.fit import kabsch_rotations_batch

    rng = np.random.default_rng(6)
    m = rng.normal(size=(50, 13, 3))
    r = m @ Rotation.random(random_state=2).as_matrix().T + rng.normal(scale=0.05, size=m.shape)
    valid = rng.uniform(size=(50, 13)) > 0.2
    valid[:3, :3], valid[:3, 3:] = True, False  # three frames with 3 points
    m[5] = np.outer(np.arange(13), [1.0, 2.0, 3.0])  # collinear
    r[5] = m[5]
    m[6] = m[6] * [1, 1, 0]  # planar ...
    r[6] = m[6] * [1, -1, 1]  # ... mirrored: the best orthogonal fit is a reflection
    R, degenerate, d, rms = kabsch_rotations_batch(m, r, valid)
    assert degenerate.tolist() == [k == 5 for k in range(50)]
    assert d[6] == 1.0  # planar: det H = 0, so the sign of its zero singular value is moot (+1)
    for k in range(50):
        if k == 5:
            continue
        v = valid[k]
        fit = hf.kabsch(m[k][v], r[k][v])
        np.testing.assert_allclose(R[k], fit.transform.rotation, atol=1e-10)
        assert rms[k] == pytest.approx(fit.rms, rel=1e-6, abs=1e-7)
