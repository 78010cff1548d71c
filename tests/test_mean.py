import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion.rotations import project_to_so3

from .strategies import random_rotation, transforms


def _explicit_mean(Ts, w):
    k = len(Ts) - 1
    weights = np.array([w ** (k - i) for i in range(len(Ts))])
    R = sum(wi * T.rotation for wi, T in zip(weights, Ts)) / weights.sum()
    t = sum(wi * T.translation for wi, T in zip(weights, Ts)) / weights.sum()
    return project_to_so3(R), t, weights.sum()


def _scatter(rng, center, dispersion, n):
    return [
        hf.Transform(
            random_rotation(rng, rng.normal(scale=dispersion)) @ center.rotation,
            center.translation + rng.normal(scale=0.1, size=3),
        )
        for _ in range(n)
    ]


@given(transforms(), st.floats(0.05, 1.0), st.integers(1, 30))
def test_mean_of_identical_transforms_is_that_transform(T, w, n):
    mean = hf.TransformMean(w)
    for _ in range(n):
        mean.push(T)
    assert mean.mean.allclose(T, atol=1e-9)
    assert mean.size == n


@settings(max_examples=30)
@given(transforms(), st.floats(0.3, 1.0), st.integers(0, 2**32 - 1))
def test_mean_commutes_with_left_multiplication(G, w, seed):
    rng = np.random.default_rng(seed)
    Ts = _scatter(rng, hf.Transform.identity(), 0.3, 15)
    a, b = hf.TransformMean(w), hf.TransformMean(w)
    for T in Ts:
        a.push(T)
        b.push(G @ T)
    assert (G @ a.mean).allclose(b.mean, atol=1e-9)


@settings(max_examples=30)
@given(st.floats(0.5, 1.0), st.integers(2, 60), st.integers(0, 2**32 - 1))
def test_recursion_equals_explicit_mean_for_translation(w, n, seed):
    rng = np.random.default_rng(seed)
    Ts = _scatter(rng, hf.Transform.identity(), 0.05, n)
    mean = hf.TransformMean(w)
    for T in Ts:
        mean.push(T)
    _, t, total = _explicit_mean(Ts, w)
    np.testing.assert_allclose(mean.mean.translation, t, atol=1e-12)
    assert mean.cumulative_weight == pytest.approx(total, rel=1e-12)


@pytest.mark.parametrize(("dispersion", "bound_deg"), [(0.01, 1e-4), (0.2, 0.2)])
def test_recursion_rotation_close_to_explicit_mean(dispersion, bound_deg):
    """Re-projecting at every step (as the reference does) stays within a small, dispersion-dependent
    distance of projecting the explicit weighted mean once (docs/method.md gives the measured sizes)."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        Ts = _scatter(rng, hf.Transform.from_quaternion(rng.normal(size=4)), dispersion, 40)
        mean = hf.TransformMean(0.95)
        for T in Ts:
            mean.push(T)
        R, t, _ = _explicit_mean(Ts, 0.95)
        worst = max(worst, np.degrees(hf.rotation_distance(mean.mean, hf.Transform(R, t))))
    assert worst < bound_deg
    assert worst > 0.0  # the two really differ: the recursion is not the one-shot projection


def test_weight_one_counts_every_sample_equally():
    mean = hf.TransformMean(1.0)
    for x in range(5):
        mean.push(hf.Transform(np.eye(3), [float(x), 0, 0]))
    assert mean.mean.translation[0] == pytest.approx(2.0)
    assert mean.cumulative_weight == pytest.approx(5.0)


def test_an_exact_tie_half_a_turn_apart_keeps_the_mean():
    """Weight 1 and a rotation half a turn from the mean: (R + R_mean) / 2 has no unique nearest
    rotation; the mean stays (it divided by zero)."""
    mean = hf.TransformMean(1.0)
    mean.push(hf.Transform.identity())
    mean.push(hf.Transform.from_quaternion([0.0, 0.0, 1.0, 0.0]))
    assert mean.mean.allclose(hf.Transform.identity()) and mean.size == 2


def test_empty_and_bad_input():
    mean = hf.TransformMean(0.9)
    assert mean.mean is None and mean.size == 0 and mean.cumulative_weight == 0.0
    with pytest.raises(hf.InputError, match="weight"):
        hf.TransformMean(0.0)
    with pytest.raises(hf.InputError, match=r"weight.*\(0, 1\]"):
        hf.TransformMean(1.5)
    with pytest.raises(hf.InputError, match="Transform"):
        mean.push(np.eye(4))
