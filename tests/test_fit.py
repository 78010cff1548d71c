"""The per-frame fit: frame by frame (streaming) and all frames at once (whole recordings) give
the same fits, the rotation kernel handles reflections and degenerate points."""

import math

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion import fit as F
from hdtfusion.joints import LAB_ROTATION_IDS


def _frames(rng, S: int, n: int = 13, n_tr: int = 1, nan_share: float = 0.05, flip_share: float = 0.2):
    """Reference and moving rows of S frames: random rigid motions, noise, missing rows, mirrored
    labels (swapped left/right rows) on some frames."""
    mirror = np.array(F.mirror_permutation("kinect", tuple(LAB_ROTATION_IDS["kinect"])))
    Q = rng.normal(scale=0.4, size=(S, n + n_tr, 3)) + [0, 0, 1]
    Q[:, n:] = Q[:, :1]  # the translation row is the pelvis
    P = np.empty_like(Q)
    for s in range(S):
        T = hf.Transform.from_quaternion(rng.normal(size=4), rng.normal(size=3))
        P[s] = T.apply(Q[s]) + rng.normal(scale=0.02, size=(n + n_tr, 3))
        if rng.random() < flip_share:
            P[s, :n] = P[s, :n][mirror]
    P[rng.random(P.shape[:2]) < nan_share] = np.nan
    return P, Q, mirror


def _scalar(P, Q, fitter):
    out = []
    for s in range(P.shape[0]):
        out.append(fitter.fit(P[s], Q[s]))
    return out


@pytest.mark.parametrize("with_mirror", [False, True])
def test_the_scalar_and_batched_fits_agree(with_mirror):
    rng = np.random.default_rng(4)
    P, Q, mirror = _frames(rng, 600)
    P[5, :11] = np.nan  # too few rotation pairs
    P[6, 13] = np.nan  # no translation pair
    Q[7, :13] = Q[7, 0] + np.outer(np.linspace(0, 1, 13), [1.0, 2.0, 0.5])  # collinear
    P[7, :13] = Q[7, :13]
    mirror = mirror if with_mirror else None
    fits = _scalar(P, Q, F.FrameFitter(13, 1, mirror))
    batch = F.fit_frames(P, Q, 13, mirror, np.full(P.shape[0], -1, dtype=np.int8))
    codes = [-1 if f.skipped is None else F.SKIP_REASONS.index(f.skipped) for f in fits]
    np.testing.assert_array_equal(batch.skip, codes)
    assert {batch.skip[5], batch.skip[6], batch.skip[7]} == {0, 1, 2}
    np.testing.assert_array_equal(batch.flipped, [f.flipped for f in fits])
    if with_mirror:
        assert 50 < batch.flipped.sum() < 200  # the mirrored frames are found (some are symmetric poses)
    ok = batch.skip < 0
    q = np.array([f.quat_xyzw for f, k in zip(fits, ok) if k])
    np.testing.assert_allclose(batch.quat_xyzw[ok], q, atol=1e-9)
    np.testing.assert_allclose(batch.translation[ok], [f.translation for f, k in zip(fits, ok) if k], atol=1e-9)
    np.testing.assert_allclose(batch.rms[ok], [f.rms for f, k in zip(fits, ok) if k], atol=1e-9)


def test_the_fit_recovers_an_exact_motion_and_its_residual():
    rng = np.random.default_rng(0)
    Q = rng.normal(size=(14, 3))
    T = hf.Transform.from_quaternion([0.1, -0.3, 0.2, 0.9], [1.0, -2.0, 0.5])
    fit = F.FrameFitter(13, 1).fit(T.apply(Q), Q)
    assert fit.skipped is None and fit.n_pairs == 13 and fit.rms < 1e-12
    assert hf.Transform.from_quaternion(fit.quat_xyzw, fit.translation).allclose(T, atol=1e-12)
    noisy = T.apply(Q) + rng.normal(scale=0.01, size=Q.shape)
    fit = F.FrameFitter(13, 1).fit(noisy, Q)
    direct = hf.kabsch(Q[:13], noisy[:13])
    assert fit.rms == pytest.approx(direct.rms, rel=1e-9)


def test_rotations_from_covariances_reflection_and_degenerate_cases():
    rng = np.random.default_rng(1)
    m = rng.normal(size=(8, 3))
    mirrored = m * [1.0, 1.0, -1.0]  # a reflection: the best proper rotation has d = -1
    H = (m - m.mean(0)).T @ (mirrored - mirrored.mean(0))
    line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
    good = (m - m.mean(0)).T @ (m - m.mean(0))  # the identity is the answer (Newton's path)
    R, degenerate, d, singular_sum = F.rotations_from_covariances(np.stack([H, line.T @ line, good, np.zeros((3, 3))]))
    sigma = np.linalg.svd(H, compute_uv=False)
    assert d[0] == -1.0 and np.linalg.det(R[0]) == pytest.approx(1.0) and np.allclose(R[0].T @ R[0], np.eye(3))
    assert singular_sum[0] == pytest.approx(sigma[0] + sigma[1] - sigma[2])
    assert degenerate.tolist() == [False, True, False, True]
    np.testing.assert_allclose(R[2], np.eye(3), atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_a_mirrored_fit_finds_the_swapped_labels(seed):
    rng = np.random.default_rng(seed)
    P, Q, mirror = _frames(rng, 1, nan_share=0.0, flip_share=0.0)
    swapped = P[0, :13][mirror]
    fit = F.mirrored_fit(Q[0, :13], swapped, mirror)
    assert fit is not None and fit[1] < 0.05  # unswapping the labels gives the true motion back
    assert F.mirrored_fit(Q[0, :13], np.full((13, 3), np.nan), mirror) is None


def test_mirror_permutation_swaps_left_and_right():
    ids = tuple(LAB_ROTATION_IDS["kinect"])
    perm = F.mirror_permutation("kinect", ids)
    names = [hf.joints.KINECT_JOINTS[ids[k]] for k in perm]
    assert names[ids.index(12)] == "SHOULDER_LEFT" and names[0] == "PELVIS"
    assert F.mirror_permutation("kinect", (0, 12)) is None  # the set is not closed under mirroring
    assert F.mirror_permutation("unknown", (0, 1, 2)) is None


def test_joint_rows_gather_and_confidences():
    rows = F.JointRows([3, 1, 9])
    s = hf.Skeleton([1, 2, 3], np.arange(9.0).reshape(3, 3), 0.0, confidences=[3.0, 1.0, 1.0])
    np.testing.assert_array_equal(rows.points(s)[:2], [[6, 7, 8], [0, 1, 2]])
    assert np.isnan(rows.points(s)[2]).all()
    np.testing.assert_array_equal(rows.confidences(s), [1.0, 3.0, -math.inf])
    low = rows.confident_points(s, 2.0)
    assert np.isnan(low[0]).all() and not np.isnan(low[1]).any()
