import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import hdtfusion as hf

from .strategies import transforms


def _acos_formula(a, b):
    d = abs(float(np.dot(a.quat_xyzw, b.quat_xyzw)))
    return 2 * np.arccos(min(1.0, d))


@given(transforms(), transforms())
def test_rotation_distance_equals_spec_formula(a, b):
    assert hf.rotation_distance(a, b) == pytest.approx(_acos_formula(a, b), abs=1e-6)


@given(transforms(), transforms(), transforms())
def test_distances_are_metrics(a, b, c):
    for dist in (hf.translation_distance, hf.rotation_distance):
        dab, dba = dist(a, b), dist(b, a)
        assert dab == pytest.approx(dba, abs=1e-12)
        assert dist(a, a) == pytest.approx(0.0, abs=1e-7)
        assert dist(a, c) <= dab + dist(b, c) + 1e-9
    assert 0.0 <= hf.rotation_distance(a, b) <= np.pi
    assert 0.0 <= hf.normalized_distance(a, b) <= 1.0


@given(transforms(), transforms(), transforms())
def test_rotation_distance_is_left_invariant(g, a, b):
    assert hf.rotation_distance(g @ a, g @ b) == pytest.approx(hf.rotation_distance(a, b), abs=1e-9)


def test_known_values():
    I = hf.Transform.identity()
    half = hf.Transform.from_quaternion([0, 0, 1, 0], [3, 4, 0])
    assert hf.translation_distance(I, half) == pytest.approx(5.0)
    assert hf.rotation_distance(I, half) == pytest.approx(np.pi)
    # the reference's defect (docs/method.md, section 4): with max_rotation = 2*pi a half turn is only 0.5
    assert hf.normalized_distance(I, hf.Transform.from_quaternion([0, 0, 1, 0])) == pytest.approx(0.5)
    assert hf.normalized_distance(I, half, max_translation=10.0, max_rotation=np.pi) == pytest.approx(1.0)
    assert hf.normalized_distance(I, half, max_translation=2.0) == 1.0  # capped
    small = hf.Transform.from_quaternion([0, 0, np.sin(1e-9), np.cos(1e-9)])
    assert hf.rotation_distance(I, small) == pytest.approx(2e-9, rel=1e-6)


def test_bad_arguments():
    I = hf.Transform.identity()
    with pytest.raises(hf.InputError, match="Transform"):
        hf.rotation_distance(I, np.eye(4))
    with pytest.raises(hf.InputError, match="max_rotation"):
        hf.normalized_distance(I, I, max_rotation=0)


@given(
    transforms(),
    transforms(max_translation=3.0),
    st.floats(0.1, 10.0),
    st.sampled_from([np.pi / 4, np.pi, 2 * np.pi]),
    st.floats(0.05, 0.95),
)
def test_normalized_distance_is_the_distance_the_cluster_buffer_decides_with(a, b, mt, mr, c):
    """It was not: the buffer took 2 acos|<q_a, q_b>| and normalized_distance the matrix atan2. Now one
    kernel: the buffer's own distance equals it to the last bit, and a second transform joins the
    first one's cluster exactly when normalized_distance says it is nearer than the threshold."""
    buf = hf.ClusterBuffer(0.95, clustering_threshold=c, max_translation=mt, max_rotation=mr)
    d = hf.normalized_distance(a, b, max_translation=mt, max_rotation=mr)
    assert buf.distance(a, b) == d
    buf.push(a, stamp=0.0)
    buf.push(b, stamp=0.1)
    assert [cl.size for cl in buf.clusters] == ([2] if d < c else [1, 1])


def test_the_rotation_distance_keeps_its_precision_near_zero():
    """2 acos|<q_a, q_b>| is 0 below about 1e-8 rad; the relative quaternion's atan2 is not."""
    tiny = hf.Transform.from_quaternion([np.sin(5e-10), 0, 0, np.cos(5e-10)])
    assert hf.rotation_distance(hf.Transform.identity(), tiny) == pytest.approx(1e-9, rel=1e-9)
