import math

import numpy as np
import pytest

import hdtfusion as hf

from .helpers import KIN_ROT, XS_ROT, pair
from .reference_impl import RefBuffer, ref_frame_transform


def yaw(a, t=(0.0, 0.0, 0.0)):
    return hf.Transform.from_quaternion([0, 0, math.sin(a / 2), math.cos(a / 2)], t)


def test_recovers_the_transform_from_one_exact_pair():
    rng = np.random.default_rng(0)
    T = yaw(0.7, (1.0, -2.0, 0.5))
    ref, mov = pair(rng, T, 0.0)
    step = hf.SkeletonAligner().align_pair(ref, mov)
    assert step.skipped is None
    assert step.frame_transform.allclose(T, atol=1e-9)
    assert step.transform.allclose(T, atol=1e-9)
    assert step.n_rotation_pairs == 13 and step.n_clusters == 1
    assert step.rms < 1e-6  # from the singular values: exact data leaves ~sqrt(eps) m


def test_original_config_reproduces_the_reference_algorithm():
    """The reference algorithm (docs/method.md, sections 1-4) with AlignerConfig.original(): rotation
    and translation within 1e-9, same clusters."""
    rng = np.random.default_rng(1)
    cfg = hf.AlignerConfig.original()
    aligner = hf.SkeletonAligner(cfg)
    ref_buf = RefBuffer(0.95, tau=10.0, c=0.5, max_t=2.0, max_r=2 * math.pi)
    T = yaw(0.3, (0.5, 0.2, 0.0))
    stamp = 0.0
    for k in range(400):
        stamp += 1 / 30
        T = hf.Transform.from_quaternion(
            [0, 0, math.sin(0.3 + 1e-3 * k), math.cos(0.3 + 1e-3 * k)], T.translation + rng.normal(scale=2e-3, size=3)
        )
        truth = T if rng.uniform() > 0.05 else yaw(math.pi * 0.9) @ T  # some flipped frames
        occluded = tuple(rng.choice(KIN_ROT, size=rng.integers(0, 8), replace=False))
        if k % 97 == 50:
            truth = hf.Transform(T.rotation, T.translation + [3.0, 0, 0])  # a jump: new cluster
        ref, mov = pair(rng, truth, stamp, noise=0.02, nan_joints=occluded)
        step = aligner.align_pair(ref, mov)
        ok = [i for i, j in enumerate(KIN_ROT) if j not in occluded]
        if len(ok) >= 3:
            M = (
                ref_frame_transform(
                    ref.positions[np.array(KIN_ROT)[ok]],
                    mov.positions[np.array(XS_ROT)[ok] - 1],
                    ref.positions[[0]],
                    mov.positions[[0]],
                )
                if 0 not in occluded
                else None
            )
            if M is None:
                assert step.skipped == "no translation pair"
                continue
            ref_buf.push(M, stamp)
            assert step.skipped is None
            np.testing.assert_allclose(step.frame_transform.matrix, M, atol=1e-9)
        else:
            assert step.skipped == "too few rotation pairs"
        assert step.n_clusters == len(ref_buf.clusters)
        assert [c.size for c in aligner.buffer.clusters] == [c.size for c in ref_buf.clusters]
        assert hf.rotation_distance(step.transform, hf.Transform.from_matrix(ref_buf.mean)) < 1e-9
        np.testing.assert_allclose(step.transform.translation, ref_buf.mean[:3, 3], atol=1e-9)


def test_nan_joints_are_dropped_not_zeroed():
    rng = np.random.default_rng(2)
    T = yaw(-0.4, (0.1, 0.2, 0.3))
    ref, mov = pair(rng, T, 0.0, nan_joints=(12, 13, 14))
    step = hf.SkeletonAligner().align_pair(ref, mov)
    assert step.n_rotation_pairs == 10
    assert step.frame_transform.allclose(T, atol=1e-9)


@pytest.mark.parametrize(
    ("nan_joints", "reason"),
    [
        ((12, 13, 14, 5, 6, 7, 22, 23, 24, 18, 19), "too few rotation pairs"),
        ((0,), "no translation pair"),
    ],
)
def test_frames_that_cannot_be_aligned_are_skipped_with_a_reason(nan_joints, reason):
    rng = np.random.default_rng(3)
    aligner = hf.SkeletonAligner()
    good = aligner.align_pair(*pair(rng, yaw(0.1), 0.0))
    step = aligner.align_pair(*pair(rng, yaw(0.1), 0.1, nan_joints=nan_joints))
    assert step.skipped == reason
    assert step.frame_transform is None
    assert step.transform.allclose(good.transform)  # the estimate holds
    assert aligner.counters[reason] == 1


def test_collinear_frame_is_skipped():
    cfg = hf.AlignerConfig()
    mov = np.zeros((23, 3))
    mov[:, 0] = np.arange(23) * 0.1  # every joint on one line
    ref = np.full((32, 3), np.nan)
    ref[KIN_ROT] = mov[np.array(XS_ROT) - 1]
    step = hf.SkeletonAligner(cfg).align_pair(
        hf.Skeleton(np.arange(32), ref, 0.0), hf.Skeleton(np.arange(1, 24), mov, 0.0)
    )
    assert step.skipped == "collinear rotation joints"


def test_min_confidence_drops_low_confidence_reference_joints():
    rng = np.random.default_rng(4)
    T = yaw(0.2)
    ref, mov = pair(rng, T, 0.0)
    pos = ref.positions.copy()
    pos[12] += 5.0  # a wrong joint...
    conf = np.full(32, 3.0)
    conf[12] = 1.0  # ...that the tracker marks as low confidence
    ref = hf.Skeleton(ref.ids, pos, 0.0, confidences=conf)
    plain = hf.SkeletonAligner(hf.AlignerConfig(body_residual=np.inf)).align_pair(ref, mov)
    filtered = hf.SkeletonAligner(hf.AlignerConfig(min_confidence=2)).align_pair(ref, mov)
    assert filtered.n_rotation_pairs == 12 and plain.n_rotation_pairs == 13
    assert filtered.frame_transform.allclose(T, atol=1e-9)
    assert not plain.frame_transform.allclose(T, atol=1e-3)
    # by default the wrong joint's residual (over 1 m) says the body has not the suit's pose
    assert hf.SkeletonAligner().align_pair(ref, mov).skipped == "no body where the suit is"


def test_skeleton_missing_a_configured_joint_id_is_handled():
    rng = np.random.default_rng(5)
    T = yaw(0.5)
    ref, mov = pair(rng, T, 0.0)
    keep = ref.ids != 24
    ref = hf.Skeleton(ref.ids[keep], ref.positions[keep], 0.0)
    step = hf.SkeletonAligner().align_pair(ref, mov)
    assert step.n_rotation_pairs == 12
    assert step.frame_transform.allclose(T, atol=1e-9)


def test_latest_pairing_consumes_both_like_the_reference_node():
    rng = np.random.default_rng(6)
    aligner = hf.SkeletonAligner(hf.AlignerConfig.original())
    ref, mov = pair(rng, yaw(0.3), 1.0)
    assert aligner.push_moving(mov) is None
    assert aligner.push_moving(mov) is None  # replaces the stored moving skeleton
    step = aligner.push_reference(ref)
    assert step is not None and step.stamp == 1.0
    assert aligner.push_reference(pair(rng, yaw(0.3), 1.1)[0]) is None  # both were cleared


def test_nearest_pairing_interpolates_the_moving_stream():
    """The moving skeleton moves linearly; interpolating it at the reference stamp is exact."""
    rng = np.random.default_rng(7)
    T = yaw(0.4, (1, 2, 3))
    base = rng.normal(scale=0.4, size=(23, 3))
    vel = np.array([0.5, 0.0, 0.0])

    def mov_at(t):
        return hf.Skeleton(np.arange(1, 24), base + vel * t, t)

    def ref_at(t):
        pos = np.full((32, 3), np.nan)
        pos[KIN_ROT] = T.apply((base + vel * t)[np.array(XS_ROT) - 1])
        return hf.Skeleton(np.arange(32), pos, t)

    steps = []
    aligner = hf.SkeletonAligner(hf.AlignerConfig(max_skew=0.05), on_step=steps.append)
    for k in range(11):
        aligner.push_moving(mov_at(k / 60))
        if k % 2 == 1 and k < 10:
            aligner.push_reference(ref_at(k / 60 + 0.005))  # between two moving samples
    aligner.flush()
    assert len(steps) == 5
    for s in steps:
        assert s.skipped is None
        assert s.frame_transform.allclose(T, atol=1e-9)
        assert 0 < s.skew <= 1 / 60


def test_nearest_pairing_skips_when_no_moving_sample_is_close():
    rng = np.random.default_rng(8)
    aligner = hf.SkeletonAligner(hf.AlignerConfig(max_skew=0.02))
    ref, mov = pair(rng, yaw(0.1), 0.0)
    aligner.push_moving(mov)
    assert aligner.push_reference(hf.Skeleton(ref.ids, ref.positions, 0.5)) is None  # pending
    step = aligner.push_reference(hf.Skeleton(ref.ids, ref.positions, 1.0))  # resolves the pending one
    assert step.stamp == 0.5 and step.skipped == "no moving skeleton within max_skew"


def test_out_of_order_and_duplicate_stamps_do_not_crash():
    rng = np.random.default_rng(9)
    aligner = hf.SkeletonAligner()
    ref, mov = pair(rng, yaw(0.1), 1.0)
    aligner.push_moving(mov)
    aligner.push_reference(ref)
    assert aligner.push_moving(mov) is None  # duplicate moving stamp
    step = aligner.push_reference(ref)  # duplicate reference stamp
    assert step.skipped == "out-of-order reference stamp"
    assert aligner.counters["out_of_order_moving"] == 1
    assert aligner.counters["out-of-order reference stamp"] == 1  # counted once, under its skip reason
    assert "out_of_order_reference" not in aligner.counters


def test_estimate_holds_while_the_reference_is_silent():
    rng = np.random.default_rng(10)
    aligner = hf.SkeletonAligner()
    T = yaw(0.3)
    for k in range(5):
        ref, mov = pair(rng, T, k / 30)
        aligner.push_moving(mov)
        aligner.push_reference(ref)
    before = aligner.transform
    for k in range(5, 200):  # occlusion: the moving stream only
        aligner.push_moving(pair(rng, T, k / 30)[1])
    assert aligner.transform == before


def test_flip_detection_rejects_a_mirrored_reference_skeleton():
    """A mirrored labelling of a left/right-symmetric body fits as well as the true one, rotated by
    about 180 degrees; with detection on it is rejected instead of pushed."""
    rng = np.random.default_rng(11)
    half = rng.normal(scale=0.3, size=(23, 3))
    # a symmetric body: left joints mirror the right ones across x = 0
    from hdtfusion.aligner import mirror_permutation

    ids = tuple(range(1, 24))
    perm = mirror_permutation("xsens", ids)
    mov = half.copy()
    for i, k in enumerate(perm):
        if k > i:
            mov[k] = mov[i] * [-1, 1, 1]
    mov[[i for i, k in enumerate(perm) if k == i], 0] = 0.0
    T = yaw(0.2)
    kin_perm = mirror_permutation("kinect", tuple(range(32)))

    def ref_skel(stamp, mirrored):
        pos = np.full((32, 3), np.nan)
        pos[KIN_ROT] = T.apply(mov[np.array(XS_ROT) - 1])
        if mirrored:
            pos = pos[list(kin_perm)]
        return hf.Skeleton(np.arange(32), pos, stamp)

    mov_s = [hf.Skeleton(np.arange(1, 24), mov, k / 30) for k in range(12)]
    for detect in (False, True):
        cfg = hf.AlignerConfig(detect_flips=detect, max_rotation=math.pi, body_residual=math.inf)  # the flip test alone
        aligner = hf.SkeletonAligner(cfg)
        steps = [aligner.align_pair(ref_skel(k / 30, mirrored=k >= 6), mov_s[k]) for k in range(12)]
        flagged = [s.flipped for s in steps]
        if detect:
            assert flagged == [False] * 6 + [True] * 6
            assert all(s.skipped == "mirrored reference skeleton" for s in steps[6:])
            assert aligner.counters == {"mirrored reference skeleton": 6}
            assert steps[-1].transform.allclose(T, atol=1e-9)
        else:
            assert not any(flagged)
            assert hf.rotation_distance(steps[7].frame_transform, T) > math.radians(150)


def test_bad_arguments():
    with pytest.raises(hf.InputError, match="AlignerConfig"):
        hf.SkeletonAligner({"weight": 0.9})
    with pytest.raises(hf.InputError, match="Skeleton"):
        hf.SkeletonAligner().align_pair(np.zeros((32, 3)), np.zeros((23, 3)))
