"""The alignment core on any input: transforms, skeletons, Kabsch-Umeyama, the streaming aligner,
the batch path, the cluster buffer and the mean, the frame tree, drift and time offset. Every
outcome is a result or an hdtfusion error, never a foreign exception (``benchmarks/fuzz.py
--sweeps`` runs it long)."""

from __future__ import annotations

import numpy as np
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import hdtfusion as hf

from .helpers import sweep_settings

#: Values no measurement has, beside plausible ones.
ODD = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, 5e-324])


def _values(data, shape, scale: float = 3.0) -> np.ndarray:
    """An array of ``shape``: plausible values, or now and then some no measurement has."""
    el = st.floats(-scale, scale, allow_nan=False)
    if data.draw(st.booleans()):
        el = st.one_of(el, ODD)
    return data.draw(arrays(np.float64, shape, elements=el, fill=st.nothing()))


def _ours_or_result(label: str, fn, *args, **kwargs):
    """Call ``fn``: a result (returned) or an hdtfusion error (None); anything else fails the test."""
    try:
        out = fn(*args, **kwargs)
    except hf.HdtfusionError as exc:
        event(f"{label}: {type(exc).__name__}")
        return None
    event(f"{label}: a result")
    return out


def _transforms(data, label: str) -> list:
    """Transforms built every way the API has, from any numbers; the ones that were built."""
    out = []
    q, t = _values(data, data.draw(st.sampled_from([(4,), (3,), (4, 1)])), 1.0), _values(data, (3,))
    out.append(_ours_or_result(f"{label} from_quaternion", hf.Transform.from_quaternion, q, t))
    m = _values(data, data.draw(st.sampled_from([(4, 4), (3, 4), (4, 4, 1)])), 1.0)
    out.append(_ours_or_result(f"{label} from_matrix", hf.Transform.from_matrix, m, orthonormalize=True))
    R = _values(data, (3, 3), 1.0)
    out.append(_ours_or_result(f"{label} Transform", hf.Transform, R, t, orthonormalize=data.draw(st.booleans())))
    return [x for x in out if x is not None]


def _skeleton(data, stamp: float, frame: str):
    """A skeleton from any ids, positions, stamp, confidences and system, or None when refused."""
    n = data.draw(st.integers(0, 26))
    ids = data.draw(
        st.sampled_from(
            [np.arange(1, n + 1), np.arange(n), np.ones(n, dtype=int), np.arange(n) - 3, np.arange(n) + 0.5]
        )
    )
    pos = _values(data, data.draw(st.sampled_from([(n, 3), (n, 3), (n, 2), (n + 1, 3)])))
    conf = data.draw(st.sampled_from([None, np.full(n, 2.0), np.full(n + 1, 2.0), np.full(n, np.nan)]))
    system = data.draw(st.sampled_from([None, "xsens", "kinect", "nobody"]))
    stamp = data.draw(st.sampled_from([stamp, stamp, np.nan, "now", 1e300]))
    return _ours_or_result("Skeleton", hf.Skeleton, ids, pos, stamp, frame, conf, system=system)


@settings(**sweep_settings(100))
@given(data=st.data())
def test_the_core_functions_raise_only_their_own_errors(data):
    # Kabsch-Umeyama on any two point sets and weights
    n = data.draw(st.integers(0, 30))
    P = _values(data, data.draw(st.sampled_from([(n, 3), (n, 3), (n, 2), (n + 1, 3)])))
    Q = _values(data, (n, 3))
    w = data.draw(st.sampled_from([None, np.ones(n), -np.ones(n), np.full(n, np.nan), np.zeros(n), np.ones(n + 1)]))
    _ours_or_result("kabsch", hf.kabsch, P, Q, w, with_scale=data.draw(st.booleans()))

    # transforms: built, composed, inverted, applied, compared
    built = _transforms(data, "a") + _transforms(data, "b")
    for T in built:
        _ours_or_result("apply", T.apply, _values(data, data.draw(st.sampled_from([(3,), (5, 3), (5, 2), (0, 3)]))))
        _ours_or_result("inverse", T.inverse)
        for U in built:
            _ours_or_result("compose", lambda a, b: a @ b, T, U)
            limits = data.draw(st.sampled_from([(2.0, 6.3), (0.0, 1.0), (np.nan, 1.0), (-1.0, 1.0)]))
            _ours_or_result("normalized_distance", hf.normalized_distance, T, U, *limits)

    # the cluster buffer and the mean, fed whatever was built, at any stamps
    weight = data.draw(st.sampled_from([1.0, 0.5, 0.0, -1.0, np.nan]))
    buffer = _ours_or_result("ClusterBuffer", hf.ClusterBuffer, weight, time_threshold=10.0)
    mean = _ours_or_result("TransformMean", hf.TransformMean, weight)
    for k, T in enumerate(built):
        if buffer is not None:
            _ours_or_result(
                "ClusterBuffer.push", buffer.push, T, data.draw(st.sampled_from([float(k), np.nan, -1e300]))
            )
        if mean is not None:
            _ours_or_result("TransformMean.push", mean.push, T)

    # the frame tree, cycles and unknown frames included
    tree = hf.FrameTree()
    names = ["world", "camera", "xsens", "camera", ""]
    for T in built:
        parent, child = data.draw(st.sampled_from(names)), data.draw(st.sampled_from(names))
        _ours_or_result("FrameTree.set", tree.set, parent, child, T)
    _ours_or_result("FrameTree.lookup", tree.lookup, data.draw(st.sampled_from(names)), "xsens")

    # the streaming aligner and the batch path on any skeletons, in any order
    ref = [_skeleton(data, 1.7e9 + k / 30, "camera") for k in range(data.draw(st.integers(0, 6)))]
    mov = [_skeleton(data, 1.7e9 + k / 60, "xsens_body") for k in range(data.draw(st.integers(0, 6)))]
    aligner = hf.SkeletonAligner()
    for s in sorted([x for x in ref + mov if x is not None], key=lambda s: (data.draw(st.integers(0, 3)),)):
        push = aligner.push_reference if s.frame_id == "camera" else aligner.push_moving
        _ours_or_result("SkeletonAligner.push", push, s)
    _ours_or_result("SkeletonAligner.flush", aligner.flush)
    _ours_or_result("align_sequence", hf.align_sequence, ref, mov)
    T = data.draw(st.integers(0, 8))
    frames = _values(data, (T, 23, 3))
    stamps = data.draw(st.sampled_from([np.arange(T) / 30.0, np.arange(T)[::-1] / 30.0, np.full(T, np.nan)]))
    _ours_or_result(
        "align_sequence (arrays)",
        hf.align_sequence,
        frames,
        _values(data, (T, 23, 3)),
        reference_stamps=stamps,
        moving_stamps=np.arange(T) / 30.0,
        reference_ids=data.draw(st.sampled_from([None, np.arange(1, 24), np.arange(23)])),
        moving_ids=np.arange(1, 24),
    )
    _ours_or_result("estimate_time_offset", hf.estimate_time_offset, ref, mov)

    # drift over any series of estimates
    K = data.draw(st.integers(0, 40))
    rot = data.draw(st.sampled_from([np.broadcast_to(np.eye(3), (K, 3, 3)), _values(data, (K, 3, 3), 1.0)]))
    _ours_or_result(
        "estimate_drift",
        hf.estimate_drift,
        data.draw(st.sampled_from([np.arange(K, dtype=float), np.zeros(K), np.arange(K)[::-1] * 1.0])),
        rot,
        _values(data, (K, 3)),
        early_fraction=data.draw(st.sampled_from([0.1, 0.0, 1.0, np.nan])),
        min_early=data.draw(st.sampled_from([5, 0, -1])),
        bins=data.draw(st.sampled_from([256, 1, 0])),
    )
