"""The time offset between two skeleton streams that share no clock."""

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion.timesync import extent_signal


def _moving_body(t: np.ndarray) -> np.ndarray:
    """Xsens MVN segment origins (23) of a body that bends and raises its arms over time."""
    rng = np.random.default_rng(0)
    base = rng.normal(scale=0.3, size=(23, 3)) + [0, 0, 1]
    pos = np.repeat(base[None], t.size, axis=0)
    pos[:, 6, 2] += 0.3 * np.sin(1.3 * t) + 0.1 * np.sin(3.1 * t)  # the head bends down and up
    pos[:, 14, 2] += 0.4 * np.sin(0.7 * t + 1.0)  # the left wrist
    pos[:, 10, 2] += 0.4 * np.sin(0.9 * t)  # the right wrist
    return pos


def test_extent_signal_is_the_head_to_ankle_distance():
    t = np.linspace(0, 1, 5)
    frames = [hf.Skeleton(np.arange(1, 24), p, s, "xsens") for p, s in zip(_moving_body(t), t)]
    stamps, sig = extent_signal(frames)
    p = _moving_body(t)
    expected = np.linalg.norm(p[:, 6] - 0.5 * (p[:, 21] + p[:, 17]), axis=1)
    np.testing.assert_allclose(stamps, t)
    np.testing.assert_allclose(sig[:, 0], expected)


@pytest.mark.parametrize("true_lag", [0.0, 0.083, -0.31])
def test_a_known_lag_between_two_frames_is_recovered(true_lag):
    """The same body in two frames (a rotation and a shift apart) and two clocks."""
    t = np.arange(0.0, 30.0, 1 / 60)
    pos = _moving_body(t)
    T = hf.Transform.from_quaternion([0, 0, np.sin(0.6), np.cos(0.6)], [2.0, -1.0, 0.3])
    ref = [hf.Skeleton(np.arange(1, 24), T.apply(p), s, "camera") for p, s in zip(pos[::2], t[::2])]
    mov = [hf.Skeleton(np.arange(1, 24), p, s - true_lag, "xsens") for p, s in zip(pos, t)]
    lag, corr = hf.estimate_time_offset(ref, mov, max_lag=0.5, signals="limbs")
    assert lag == pytest.approx(true_lag, abs=0.003) and corr > 0.99


def test_bad_arguments_are_refused():
    t = np.arange(0.0, 2.0, 0.1)
    frames = [hf.Skeleton(np.arange(1, 24), p, s, "xsens") for p, s in zip(_moving_body(t), t)]
    with pytest.raises(hf.InputError, match="max_lag"):
        hf.estimate_time_offset(frames, frames, max_lag=0)
    with pytest.raises(hf.InputError, match="signals"):
        hf.estimate_time_offset(frames, frames, signals="everything")
    with pytest.raises(hf.InputError, match="at least 5 frames"):
        hf.estimate_time_offset(frames[:3], frames)


def test_time_offset_recovers_a_known_lag():
    """Simulated streams sharing no clock: the inertial one is shifted by a known lag. (With the
    simulator's 2 cm markerless noise and its slow motions the signal is weak; the method itself is
    checked here on a low-noise session, the real take below checks it on real noise.)"""
    from hdtfusion.app.sim import ScenarioConfig, simulate

    sess = simulate(
        ScenarioConfig(
            duration_s=60.0,
            seed=1,
            outage_s=0,
            markerless_noise_m=0.001,
            occluded_noise_m=0.0,
            inertial_noise_m=0.0005,
            flips_per_min=0,
            outlier_rate=0,
        )
    )
    refs = list(sess.markerless_skeletons())
    for true_lag in (0.137, -0.21):
        movs = [hf.Skeleton(s.ids, s.positions, s.stamp - true_lag, s.frame_id) for s in sess.inertial_skeletons()]
        for signals in ("extent", "limbs"):
            lag, corr = hf.estimate_time_offset(refs, movs, max_lag=0.5, signals=signals)
            assert lag == pytest.approx(true_lag, abs=0.01) and corr > 0.9, signals
    with pytest.raises(hf.InputError, match="max_lag"):
        hf.estimate_time_offset(refs, movs, max_lag=0)


def test_a_generic_skeleton_with_no_known_joint_gives_nan_without_a_warning():
    """Ids of neither tracker: the spread of the known joints; a frame with none is NaN, silently
    (the offset search drops it), not numpy's empty-mean warning."""
    import warnings

    ids = np.arange(100, 105)
    pts = np.random.default_rng(1).normal(size=(5, 3))
    frames = [hf.Skeleton(ids, pts, 0.0), hf.Skeleton(ids, np.full((5, 3), np.nan), 0.1)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, sig = extent_signal(frames)
    np.testing.assert_allclose(sig[0, 0], np.sqrt(np.mean(np.sum((pts - pts.mean(axis=0)) ** 2, axis=1))))
    assert np.isnan(sig[1, 0])
