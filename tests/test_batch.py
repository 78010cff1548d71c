"""align_sequence gives the same steps as streaming, faster."""

import dataclasses
import itertools

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion.app.sim import ScenarioConfig, simulate


@pytest.fixture(scope="module")
def streams():
    s = simulate(ScenarioConfig(duration_s=60.0, seed=4, flips_per_min=10.0, outlier_rate=0.02))
    return s, list(s.markerless_skeletons()), list(s.inertial_skeletons())


def _stream(config, refs, movs):
    steps = []
    aligner = hf.SkeletonAligner(config, on_step=steps.append)
    events = sorted([(m.stamp, 0, m) for m in movs] + [(r.stamp, 1, r) for r in refs], key=lambda e: (e[0], e[1]))
    for _, kind, skel in events:
        (aligner.push_reference if kind else aligner.push_moving)(skel)
    aligner.flush()
    return steps


@pytest.mark.parametrize(
    "config",
    [
        hf.AlignerConfig.lab_default(),
        hf.AlignerConfig.original(),
        hf.AlignerConfig(min_confidence=2, max_skew=0.01),
        hf.AlignerConfig.lab_default().replace(min_confidence=2, time_threshold=0.5),
    ],
    ids=["lab_default", "original", "min_confidence", "short_memory"],
)
def test_equals_streaming(streams, config):
    _, refs, movs = streams
    batch = hf.align_sequence(refs, movs, config)
    steps = _stream(config, refs, movs)
    assert len(batch) == len(steps)
    assert batch.skipped == [s.skipped for s in steps]
    assert batch.n_clusters.tolist() == [s.n_clusters for s in steps]
    assert batch.flipped.tolist() == [s.flipped for s in steps]
    for i, s in enumerate(steps):
        b = batch.step(i)
        assert b.stamp == s.stamp
        assert b.n_rotation_pairs == s.n_rotation_pairs
        for x, y in ((b.frame_transform, s.frame_transform), (b.transform, s.transform)):
            assert (x is None) == (y is None)
            if x is not None:
                assert hf.rotation_distance(x, y) < 1e-9
                np.testing.assert_allclose(x.translation, y.translation, atol=1e-9)
        if not np.isnan(s.rms):
            assert b.rms == pytest.approx(s.rms, abs=1e-7)
    if config.detect_flips:
        assert batch.flipped.sum() > 0  # the scenario has flips and they are caught


def test_arrays_and_skeletons_give_the_same_result(streams):
    s, refs, movs = streams
    cfg = hf.AlignerConfig.lab_default().replace(min_confidence=2)
    a = hf.align_sequence(refs, movs, cfg)
    b = s.align(cfg)
    np.testing.assert_array_equal(a.skip_code, b.skip_code)
    np.testing.assert_allclose(a.translation, b.translation, atol=1e-12, equal_nan=True)


def test_transform_at_is_causal(streams):
    _, refs, movs = streams
    res = hf.align_sequence(refs, movs, hf.AlignerConfig.lab_default())
    R, t = res.transform_at([res.stamps[0] - 1.0, res.stamps[10], res.stamps[10] + 1e-6])
    assert np.isnan(t[0]).all()
    np.testing.assert_array_equal(t[1], res.translation[10])
    np.testing.assert_array_equal(t[2], res.translation[10])


def test_in_frame_gives_world_from_inertial_as_root_transform_does(streams):
    s, refs, movs = streams
    res = hf.align_sequence(refs, movs, hf.AlignerConfig.lab_default())
    assert (res.reference_frame, res.moving_frame) == ("depth_camera_link", "xsens")
    tree = hf.FrameTree()
    tree.set("world", "depth_camera_link", s.T_world_camera)
    tree.set("xsens", "xsens_body", hf.Transform.from_quaternion([0, 0, 0.6, 0.8], [0.1, -0.2, 0.3]))
    R, t = res.in_frame(tree, "world", moving_frame="xsens_body")
    for k in (len(res) // 3, len(res) - 1):
        step = res.step(k)
        root_ref, root_mov, T = hf.root_transform(tree, step.transform, "depth_camera_link", "xsens_body")
        assert (root_ref, root_mov) == ("world", "xsens")
        np.testing.assert_allclose(R[k], T.rotation, atol=1e-12)
        np.testing.assert_allclose(t[k], T.translation, atol=1e-12)
    # against the simulator's truth: the estimate in world is the inertial frame's true drift
    R_w, t_w = res.in_frame(tree, "world")
    k = len(res) - 1
    i = np.searchsorted(s.inertial_stamps, res.stamps[k])
    assert np.linalg.norm(t_w[k] - s.T_world_inertial_translation[i]) < 0.1
    arrays = s.align(hf.AlignerConfig.lab_default())
    with pytest.raises(hf.InputError, match="reference_frame"):
        arrays.in_frame(tree, "world")
    with pytest.raises(hf.InputError):
        res.in_frame(tree, "nowhere")


def test_a_result_prints_in_one_line_and_tells_time_from_its_start(streams):
    _, refs, movs = streams
    res = hf.align_sequence(refs, movs, hf.AlignerConfig.lab_default())
    text = repr(res)
    assert "\n" not in text and len(text) < 300 and f"{len(res):,} steps" in text and "flipped" in text
    assert res.elapsed[0] == 0.0 and res.elapsed[-1] == pytest.approx(res.stamps[-1] - res.start)
    assert res.aligned.sum() == len(res) - sum(res.skip_counts().values())


def test_bad_input():
    with pytest.raises(hf.InputError, match="stamps"):
        hf.align_sequence(np.zeros((5, 32, 3)), np.zeros((5, 23, 3)))
    with pytest.raises(hf.InputError, match=r"\(T, N, 3\)"):
        hf.align_sequence(
            np.zeros((5, 32)), np.zeros((5, 23, 3)), reference_stamps=np.arange(5), moving_stamps=np.arange(5)
        )
    with pytest.raises(hf.InputError, match="Skeleton"):
        hf.align_sequence([1, 2], [3, 4])


def _with_joint(skeletons, k, row, value):
    s = skeletons[k]
    pos = s.positions.copy()
    pos[row] = value
    out = list(skeletons)
    out[k] = hf.Skeleton(s.ids, pos, s.stamp, s.frame_id, s.confidences, system=s.system, check=False)
    return out


@pytest.mark.parametrize("value", [np.inf, -np.inf, 1e300])
def test_a_joint_no_measurement_has_counts_as_missing_in_both_paths(streams, value):
    """An infinity or 1e300 in a reference joint (what a damaged recording's bytes may decode to,
    readers building skeletons unchecked) is a missing joint, as NaN is, in the batch and the
    streaming path alike: before, the covariance overflowed and no SVD converged."""
    _, refs, movs = streams
    config = hf.AlignerConfig.lab_default()
    k, row = len(refs) // 2, int(np.flatnonzero(np.isin(refs[0].ids, config.rotation_ids["kinect"]))[0])
    as_nan = hf.align_sequence(_with_joint(refs, k, row, np.nan), movs, config)
    bad = _with_joint(refs, k, row, value)
    batch = hf.align_sequence(bad, movs, config)
    steps = _stream(config, bad, movs)
    assert batch.skipped == as_nan.skipped == [s.skipped for s in steps]
    np.testing.assert_array_equal(batch.n_rotation_pairs, as_nan.n_rotation_pairs)
    np.testing.assert_allclose(batch.translation, as_nan.translation, atol=1e-12)
    np.testing.assert_allclose(batch.rms, as_nan.rms, atol=1e-12)
    arrays = hf.align_sequence(
        np.stack([r.positions for r in bad]),
        np.stack([m.positions for m in movs]),
        config,
        reference_stamps=[r.stamp for r in bad],
        moving_stamps=[m.stamp for m in movs],
        reference_ids=refs[0].ids,
        moving_ids=movs[0].ids,
    )
    np.testing.assert_allclose(arrays.rms, as_nan.rms, atol=1e-12)


def test_a_reference_skeleton_with_confidences_and_none_of_the_joints_is_a_frame_without_pairs():
    """A skeleton with confidences but none of the configured joints (an empty one): no pairs, the
    frame skipped for it (its confidences were read at index 0 of an empty array)."""
    empty = hf.Skeleton(np.zeros(0, dtype=int), np.zeros((0, 3)), 1.0, "camera", np.zeros(0))
    moving = hf.Skeleton(np.arange(1, 24), np.zeros((23, 3)), 1.0, "xsens")
    res = hf.align_sequence([empty], [moving], hf.AlignerConfig(min_confidence=2))
    assert [hf.SKIP_REASONS[k] for k in res.skip_code] == ["too few rotation pairs"]


@pytest.mark.parametrize("cuts", [(0.5,), (0.1, 0.35, 0.6, 0.61, 0.9), tuple(np.linspace(0.02, 0.98, 40))])
@pytest.mark.parametrize(
    "config",
    [
        hf.AlignerConfig.lab_default(),
        hf.AlignerConfig.original().replace(pairing="nearest"),
        hf.AlignerConfig(min_confidence=2, max_skew=0.01),
    ],
    ids=["lab_default", "original_nearest", "min_confidence"],
)
def test_windows_carried_by_a_state_give_the_steps_of_the_whole(streams, config, cuts):
    """The reference frames in consecutive windows, each with the moving frames within max_skew of
    it, through one SequenceState: the steps of the whole recording aligned at once, step by step
    (the buffer's means, the cluster counts, the flips, the skip reasons, the pairing)."""
    _, refs, movs = streams
    whole = hf.align_sequence(refs, movs, config)
    state = hf.SequenceState(config)
    edges = [0, *(int(c * len(refs)) for c in cuts), len(refs)]
    ms = np.array([m.stamp for m in movs])
    parts = []
    for a, b in itertools.pairwise(edges):
        lo, hi = refs[a].stamp - config.max_skew, refs[b - 1].stamp + config.max_skew
        window = [m for m, t in zip(movs, ms) if lo <= t <= hi]
        parts.append(hf.align_sequence(refs[a:b], window, state=state))
    assert sum(len(p) for p in parts) == len(whole)
    cat = {k: np.concatenate([getattr(p, k) for p in parts]) for k in ("skip_code", "n_clusters", "flipped", "stamps")}
    for k, v in cat.items():
        np.testing.assert_array_equal(v, getattr(whole, k), err_msg=k)
    for k in ("rotation", "translation", "frame_rotation", "frame_translation", "skew", "rms"):
        got = np.concatenate([getattr(p, k) for p in parts])
        np.testing.assert_allclose(got, getattr(whole, k), rtol=0, atol=1e-12, equal_nan=True, err_msg=k)


def test_a_state_refuses_latest_pairing_and_align_sequence_a_foreign_state():
    with pytest.raises(hf.InputError, match="latest"):
        hf.SequenceState(hf.AlignerConfig(pairing="latest"))
    with pytest.raises(hf.InputError, match="SequenceState"):
        hf.align_sequence(np.zeros((1, 32, 3)), np.zeros((1, 23, 3)), reference_stamps=[0.0], moving_stamps=[0.0],
                          state={"aligner": None})  # fmt: skip


def test_a_skeleton_series_is_aligned_as_its_arrays(streams):
    """align_sequence takes a SkeletonSeries with its own stamps, ids and confidences: the steps of
    the same frames given as arrays; passing stamps beside a series is refused."""
    s, _, _ = streams
    hb = s.markerless_has_body
    ref = hf.SkeletonSeries(s.markerless_stamps[hb], s.markerless_ids, s.markerless_positions[hb],
                            s.markerless_confidences[hb], "depth_camera_link", "kinect")  # fmt: skip
    nan_conf = np.full(s.inertial_positions.shape[:2], np.nan)
    mov = hf.SkeletonSeries(s.inertial_stamps, s.inertial_ids, s.inertial_positions, nan_conf, "xsens", "xsens")
    cfg = hf.AlignerConfig(min_confidence=2)
    got = hf.align_sequence(ref, mov, cfg)
    want = s.align(cfg)
    assert got.skipped == want.skipped
    np.testing.assert_array_equal(got.translation, want.translation)
    with pytest.raises(hf.InputError, match="is a SkeletonSeries"):
        hf.align_sequence(ref, mov, cfg, reference_stamps=ref.stamps)
    with pytest.raises(hf.InputError, match=r"positions \(T, J, 3\), confidence \(T, J\); got shapes"):
        hf.SkeletonSeries(ref.stamps[:-1], ref.ids, ref.positions, ref.confidence, "c", "kinect")


def test_steps_gathered_into_one_result_equal_the_batch():
    s = simulate(ScenarioConfig(duration_s=60.0, seed=6, flips_per_min=4.0))
    batch = s.align(hf.AlignerConfig.lab_default())
    again = hf.SequenceAlignment.from_steps([batch.step(i) for i in range(len(batch))])
    for f in dataclasses.fields(batch):
        a, b = getattr(batch, f.name), getattr(again, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype.kind == b.dtype.kind and a.shape == b.shape, f.name
            np.testing.assert_allclose(a, b, atol=1e-12, err_msg=f.name) if a.dtype.kind == "f" else (
                np.testing.assert_array_equal(a, b, err_msg=f.name)
            )
    assert len(hf.SequenceAlignment.from_steps([])) == 0
    for bad in (batch.step(0), [batch.step(0), "step"], 3):
        with pytest.raises(hf.InputError, match="AlignmentStep"):
            hf.SequenceAlignment.from_steps(bad)
