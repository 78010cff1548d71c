r"""Pairing the two streams in time, in one place.

The scalar path for streaming and the batched path for whole recordings, side by side (tested
equal).

``"nearest"`` pairing (hdtfusion's default) takes, for a reference stamp :math:`t`, the moving
samples :math:`t_a \le t \le t_b` that bracket it. When both are within ``max_skew`` of
:math:`t` the moving points are interpolated linearly,
:math:`q(t) = q_a + \frac{t - t_a}{t_b - t_a}(q_b - q_a)`; otherwise the nearer one is taken if
it is within ``max_skew``; otherwise the frame has no moving skeleton. The skew reported is the
distance in time to the nearer sample. ``"latest"`` pairing is the reference node's: the latest
skeleton of each stream, both forgotten once paired.

These are kernels of the aligner's two paths: they take what :class:`~hdtfusion.SkeletonAligner`
and :func:`hdtfusion.align_sequence` have checked, and check nothing themselves.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np

__all__ = ["increasing", "interpolate_moving", "interpolate_moving_batch", "pair_latest_batch"]


def interpolate_moving(
    stamps: Sequence[float], points: Sequence[np.ndarray], t: float, max_skew: float
) -> tuple[np.ndarray | None, float]:
    """Interpolate moving points at time ``t`` from time-sorted samples.

    Interpolates linearly between the two samples that bracket ``t`` when both are within
    ``max_skew``; otherwise takes the nearer sample if it is within ``max_skew``; otherwise None.
    Returns ``(points or None, skew)`` where skew is the distance in time to the nearer sample.

    Parameters
    ----------
    stamps : sequence of float
        The moving samples' stamps, increasing.
    points : sequence of ndarray, shape (J, 3)
        Their points.
    t : float
        The reference stamp.
    max_skew : float
        The largest time to a sample that still counts, seconds.

    Returns
    -------
    points : ndarray, shape (J, 3), or None
        As above.
    skew : float
        As above.
    """
    k = bisect.bisect_left(stamps, t)  # stamps[k-1] < t <= stamps[k]
    n = len(stamps)
    if k < n and stamps[k] == t:
        return points[k], 0.0
    before = t - stamps[k - 1] if k > 0 else math.inf
    after = stamps[k] - t if k < n else math.inf
    skew = min(before, after)
    if before <= max_skew and after <= max_skew:
        a = before / (before + after)
        return points[k - 1] + a * (points[k] - points[k - 1]), skew
    if skew <= max_skew:
        return (points[k - 1] if before <= after else points[k]), skew
    return None, skew


def increasing(stamps: np.ndarray, before: float = -np.inf) -> np.ndarray:
    """Return the mask of the stamps later than every one before them (and than ``before``).

    The rule by which both aligners keep a stream's samples: one not after the latest so far is
    out of order. ``before`` is the latest of the samples that came before ``stamps``.

    Parameters
    ----------
    stamps : ndarray, shape (K,)
        Seconds, in arrival order.
    before : float
        The latest stamp before them.

    Returns
    -------
    ndarray of bool, shape (K,)
        True where the stamp is kept.
    """
    if stamps.size == 0:
        return np.ones(0, dtype=bool)
    prev = np.maximum.accumulate(np.concatenate([[before], stamps[:-1]]))
    return stamps > prev


def interpolate_moving_batch(
    ms: np.ndarray, mp: np.ndarray, rs: np.ndarray, max_skew: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised :func:`interpolate_moving` for every reference stamp ``rs``.

    ``ms`` (K,) strictly increasing moving stamps, ``mp`` (K, J, 3) their points. Returns the
    points ``(S, J, 3)`` (NaN where none), the skews ``(S,)`` and a mask of the stamps with none.

    Parameters
    ----------
    ms : ndarray, shape (K,)
        Moving stamps, strictly increasing.
    mp : ndarray, shape (K, J, 3)
        Their points.
    rs : ndarray, shape (S,)
        Reference stamps.
    max_skew : float
        As :func:`interpolate_moving`.

    Returns
    -------
    points : ndarray, shape (S, J, 3)
        NaN where none.
    skew : ndarray, shape (S,)
        Seconds to the nearer sample.
    none : ndarray of bool, shape (S,)
        The stamps with no sample within ``max_skew``.
    """
    S, K = rs.shape[0], mp.shape[1]
    if ms.size == 0 or S == 0:
        return np.full((S, K, 3), np.nan), np.full(S, np.inf), np.ones(S, dtype=bool)
    k = np.searchsorted(ms, rs, side="left")
    has_after = k < ms.size
    has_before = k > 0
    kb = np.clip(k - 1, 0, ms.size - 1)
    ka = np.clip(k, 0, ms.size - 1)
    exact = has_after & (ms[ka] == rs)
    before = np.where(has_before, rs - ms[kb], np.inf)
    after = np.where(has_after, ms[ka] - rs, np.inf)
    before = np.where(exact, np.inf, before)
    after = np.where(exact, 0.0, after)
    skew = np.minimum(before, after)
    both = (before <= max_skew) & (after <= max_skew) & ~exact
    near = ~both & (skew <= max_skew)
    use_before = near & (before <= after)
    use_after = (near & ~use_before) | exact
    a = np.where(both, before / np.where(both, before + after, 1.0), 0.0)
    none = ~(both | near | exact)
    # the earlier sample (both, use_before) or the later one (use_after, exact); then the
    # interpolation of the bracketed ones (np.take: much faster than fancy indexing here)
    Q = np.take(mp, np.where(use_after, ka, kb), axis=0)
    bi = np.flatnonzero(both)
    Q[bi] += a[bi, None, None] * (np.take(mp, ka[bi], axis=0) - Q[bi])
    Q[none] = np.nan
    skew = np.where(exact, 0.0, skew)
    return Q, skew, none


def pair_latest_batch(rs: np.ndarray, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pair the streams as the reference node does: the latest of each.

    Pairs formed by the reference node (latest of each, both cleared after a pair), with the two
    streams merged by stamp (moving first on equal stamps).

    Parameters
    ----------
    rs : ndarray, shape (S,)
        Reference stamps.
    ms : ndarray, shape (K,)
        Moving stamps.

    Returns
    -------
    reference : ndarray of int
        The reference sample of each pair.
    moving : ndarray of int
        The moving sample of each pair.
    """
    events = sorted([(s, 0, i) for i, s in enumerate(ms.tolist())] + [(s, 1, i) for i, s in enumerate(rs.tolist())])
    ref_i, mov_i = [], []
    lr = lm = None
    for _, kind, i in events:
        if kind == 1:
            lr = i
        else:
            lm = i
        if lr is not None and lm is not None:
            ref_i.append(lr)
            mov_i.append(lm)
            lr = lm = None
    return np.array(ref_i, dtype=np.int64), np.array(mov_i, dtype=np.int64)
