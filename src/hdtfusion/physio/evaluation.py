"""Matching detected events (R peaks, SCR onsets) with reference ones, for validation."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import as_float_array, check_positive, check_shape

__all__ = ["match_events"]


def match_events(detected: Any, truth: Any, tolerance: float) -> tuple[float, np.ndarray]:
    """One-to-one matches of event times within ``tolerance``, nearest first.

    Returns the F1 score :math:`2PR/(P+R)` (precision :math:`P` = matched / detected, recall
    :math:`R` = matched / true; 0 when nothing matches) and the matched absolute errors.

    Parameters
    ----------
    detected, truth : array_like
        Event times.
    tolerance : float
        The largest error of a match, in the times' unit.

    Returns
    -------
    f1 : float
        As above.
    errors : ndarray
        The matched absolute errors.
    """
    det = check_shape(as_float_array(detected, "detected"), (None,), "detected")
    tru = check_shape(as_float_array(truth, "truth"), (None,), "truth")
    tol = check_positive(tolerance, "tolerance")
    order = np.argsort(det)
    det = det[order]
    used = np.zeros(len(det), dtype=bool)
    errors = []
    for t in tru:
        lo, hi = np.searchsorted(det, t - tol, "left"), np.searchsorted(det, t + tol, "right")
        cand = [k for k in range(lo, hi) if not used[k]]
        if cand:
            best = min(cand, key=lambda k: abs(det[k] - t))
            used[best] = True
            errors.append(abs(det[best] - t))
    tp = len(errors)
    if tp == 0:
        return 0.0, np.zeros(0)
    p, r = tp / len(det), tp / len(tru)
    return 2 * p * r / (p + r), np.array(errors)
