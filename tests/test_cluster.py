import logging
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hdtfusion as hf

from .reference_impl import RefBuffer
from .strategies import random_rotation


def at(x, y=0.0, z=0.0, yaw=0.0):
    return hf.Transform.from_quaternion([0, 0, math.sin(yaw / 2), math.cos(yaw / 2)], [x, y, z])


def sizes(buf):
    return [c.size for c in buf.clusters]


def test_first_push_creates_a_cluster_and_the_output():
    buf = hf.ClusterBuffer(0.95)
    assert buf.mean is None and buf.clusters == ()
    buf.push(at(1.0), stamp=0.0)
    assert sizes(buf) == [1]
    assert buf.mean.allclose(at(1.0))
    assert buf.clusters[0].last_stamp == 0.0


def test_near_transform_joins_the_nearest_cluster():
    buf = hf.ClusterBuffer(0.5)
    buf.push(at(0.0), 0.0)
    buf.push(at(3.0), 0.1)  # far: second cluster
    buf.push(at(2.9), 0.2)  # nearest is the second one
    assert sizes(buf) == [2, 1]
    # the grown cluster moved ahead; its mean is (0.5 * 3.0 + 2.9) / 1.5
    assert buf.mean.translation[0] == pytest.approx((0.5 * 3.0 + 2.9) / 1.5)
    assert buf.clusters[0].last_stamp == 0.2


def test_jump_opens_a_new_cluster_and_output_stays():
    buf = hf.ClusterBuffer(0.95)
    for k in range(3):
        buf.push(at(0.0), 0.1 * k)
    buf.push(at(1.5), 0.3)  # 1.5 m / 2 m = 0.75 >= 0.5
    assert sizes(buf) == [3, 1]
    assert buf.mean.allclose(at(0.0))


def test_sort_keeps_order_on_ties_and_promotes_a_larger_cluster():
    buf = hf.ClusterBuffer(0.95, time_threshold=0)
    buf.push(at(0.0), 0.0)
    buf.push(at(0.0), 0.1)
    buf.push(at(5.0), 0.2)
    buf.push(at(5.0), 0.3)  # tie 2-2: the older cluster stays first
    assert sizes(buf) == [2, 2]
    assert buf.mean.translation[0] == pytest.approx(0.0)
    buf.push(at(5.0), 0.4)  # now larger: promoted
    assert sizes(buf) == [3, 2]
    assert buf.mean.translation[0] == pytest.approx(5.0)


def test_distance_cleanup_drops_the_runner_up_when_means_meet():
    buf = hf.ClusterBuffer(0.95, time_threshold=0)
    for k in range(5):
        buf.push(at(0.0), 0.1 * k)
    buf.push(at(1.2), 1.0)  # 0.6: a second cluster
    assert sizes(buf) == [5, 1]
    # 0.55 m is nearer the first mean (0.275) than the second (0.325): each push drags the first
    # mean towards the runner-up, 0.10, 0.18, 0.23 m; at 0.23 m the two means are 0.97 m (0.48) apart
    buf.push(at(0.55), 1.1)
    assert sizes(buf) == [6, 1]
    buf.push(at(0.55), 1.2)
    assert sizes(buf) == [7, 1]
    buf.push(at(0.55), 1.3)
    assert sizes(buf) == [8]
    assert buf.mean.translation[0] == pytest.approx(0.233, abs=1e-3)


def test_time_cleanup_scales_with_the_square_root_of_size():
    buf = hf.ClusterBuffer(0.95, time_threshold=1.0)
    for k in range(4):
        buf.push(at(0.0), 0.0 + 0.01 * k)  # size 4: lives 1 * sqrt(4) = 2 s after its last push
    buf.push(at(5.0), 0.5)  # size 1: lives 1 s
    assert sizes(buf) == [4, 1]
    buf.push(at(0.0), 1.55)  # second cluster is 1.05 s old > 1 s -> dropped; first is 1.52 s old < 2 s
    assert sizes(buf) == [5]
    buf.push(at(9.0), 1.55 + 1.0 * math.sqrt(5) + 0.01)  # first expired (age > sqrt(5) s): fresh start
    assert sizes(buf) == [1]
    assert buf.mean.translation[0] == pytest.approx(9.0)


def test_nonpositive_time_threshold_never_expires():
    buf = hf.ClusterBuffer(0.95, time_threshold=0.0)
    buf.push(at(0.0), 0.0)
    buf.push(at(0.0), 1e6)
    assert sizes(buf) == [2]


def test_reference_defaults_never_split_on_rotation_alone():
    """The reference's defect (docs/method.md, section 4): with max_rotation = 2*pi any turn short of
    pi is below 0.5 normalized and joins."""
    ref = hf.ClusterBuffer(0.95, max_rotation=2 * math.pi)
    fixed = hf.ClusterBuffer(0.95, max_rotation=math.pi)
    for buf in (ref, fixed):
        for k in range(5):
            buf.push(at(0.0), 0.1 * k)
        buf.push(at(0.0, yaw=math.pi * 0.95), 1.0)
    assert sizes(ref) == [6]  # averaged in: the output swings
    assert hf.rotation_distance(ref.mean, at(0.0)) > 0.04  # one frame in six, weighted 1/5.3
    assert sizes(fixed) == [5, 1]  # rejected into its own cluster
    assert fixed.mean.allclose(at(0.0))


def test_threshold_outside_unit_interval_falls_back(caplog):
    with caplog.at_level(logging.WARNING):
        buf = hf.ClusterBuffer(0.95, clustering_threshold=1.5)
    assert buf.clustering_threshold == 0.5
    assert "outside (0, 1)" in caplog.text


def test_bad_arguments():
    with pytest.raises(hf.InputError, match="weight"):
        hf.ClusterBuffer(-1)
    with pytest.raises(hf.InputError, match="max_translation"):
        hf.ClusterBuffer(0.9, max_translation=0)
    buf = hf.ClusterBuffer(0.9)
    with pytest.raises(hf.InputError, match="stamp"):
        buf.push(at(0.0), float("nan"))
    with pytest.raises(hf.InputError, match="Transform"):
        buf.push(np.eye(4), 0.0)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([2 * math.pi, math.pi]), st.floats(0.5, 1.0))
def test_matches_the_reference_algorithm(seed, max_r, w):
    """Random streams with jumps, flips and gaps: same cluster sizes and output as the reference algorithm to 1e-9."""
    rng = np.random.default_rng(seed)
    ours = hf.ClusterBuffer(w, time_threshold=1.0, max_rotation=max_r)
    ref = RefBuffer(w, tau=1.0, max_r=max_r)
    stamp = 0.0
    base = at(0.0)
    for _ in range(150):
        stamp += rng.exponential(0.05) + (2.0 if rng.uniform() < 0.02 else 0.0)
        u = rng.uniform()
        if u < 0.05:
            base = at(*rng.uniform(-3, 3, size=3))
        R = random_rotation(rng, rng.normal(scale=0.05))
        if rng.uniform() < 0.1:
            R = at(0, yaw=math.pi * rng.uniform(0.7, 1.0)).rotation @ R
        T = hf.Transform(R @ base.rotation, base.translation + rng.normal(scale=0.05, size=3))
        ours.push(T, stamp)
        ref.push(T.matrix, stamp)
        assert sizes(ours) == [c.size for c in ref.clusters]
        np.testing.assert_allclose(ours.mean.matrix, ref.mean, atol=1e-9)
