r"""Nonlinear heart-rate variability of NN intervals (:func:`hrv_nonlinear`).

With :math:`NN_i` in ms, :math:`i = 1..n`:

- **Poincaré plot** (Brennan et al. 2001): the pairs :math:`(NN_i, NN_{i+1})` turned by 45°,
  :math:`x_i = (NN_i - NN_{i+1})/\sqrt2`, :math:`y_i = (NN_i + NN_{i+1})/\sqrt2`;
  ``sd1_ms`` :math:`= \mathrm{sd}(x)` and ``sd2_ms`` :math:`= \mathrm{sd}(y)` (ddof = 1), the spread
  across and along the line of identity; ``sd1_sd2`` their ratio. Only pairs of contiguous
  intervals count (``breaks``).
- **DFA** :math:`\alpha_1` (Peng et al. 1995): the integrated series
  :math:`Y_k = \sum_{i \le k} (NN_i - \overline{NN})` is cut, for each box size
  :math:`s \in` :data:`DFA_SCALES` (4-16 beats), into boxes of :math:`s` samples starting every
  :math:`\lfloor s/2 \rfloor` (half overlap, the last start before :math:`n - s`); a straight line
  is fitted by least squares in each box and :math:`F(s) = \sqrt{\overline{\mathrm{var}(Y -
  \hat Y)}}` over the boxes (boxes of numerically zero variance, under :math:`10^{-8}` of the
  largest, left out); :math:`\alpha_1` is the slope of :math:`\log_2 F(s)` against
  :math:`\log_2 s`. These are neurokit2's conventions (``hrv_nonlinear`` with
  ``dfa_windows=[(4, 16), ...]``), which the tests hold it to.
- **Sample entropy** (Richman and Moorman 2000), :math:`m = 2`, :math:`r = 0.2\,\mathrm{sd}(NN)`
  (ddof = 1): over the :math:`n - m` templates of length :math:`m` and the same number of length
  :math:`m + 1`, with :math:`B` and :math:`A` their pairs :math:`i \ne j` within :math:`r`
  (Chebyshev distance, :math:`\le r`), :math:`\mathrm{SampEn} = -\ln(A/B)`; infinite when no pair of
  length :math:`m+1` matches, NaN when none of length :math:`m` does. Its cost is quadratic in
  :math:`n`: over :data:`SAMPEN_MAX_N` intervals (about eleven hours at 75 bpm) it is NaN, not
  computed; its memory stays a few megabytes at any :math:`n` (tiles of 512 by 8,192 pairs).

DFA and sample entropy are computed on the series as given: ``breaks`` do not split them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import as_array
from ..errors import InputError
from ._checks import AsDict, intervals

__all__ = [
    "DFA_SCALES",
    "SAMPEN_M",
    "SAMPEN_MAX_N",
    "SAMPEN_R",
    "HrvNonlinear",
    "check_breaks",
    "hrv_nonlinear",
    "successive_pairs",
]

#: Box sizes of DFA alpha1 (beats).
DFA_SCALES = tuple(range(4, 17))
#: Template length of the sample entropy.
SAMPEN_M = 2
#: Tolerance of the sample entropy, in standard deviations of the series.
SAMPEN_R = 0.2
#: The most intervals the sample entropy is computed on (its cost is quadratic; NaN beyond).
SAMPEN_MAX_N = 50_000


@dataclass(frozen=True)
class HrvNonlinear(AsDict):
    """Nonlinear HRV of ``n`` NN intervals (definitions in :mod:`hdtfusion.physio.nonlinear`)."""

    sd1_ms: float
    sd2_ms: float
    sd1_sd2: float
    dfa_alpha1: float
    sample_entropy: float
    n: int


def successive_pairs(nn: np.ndarray, breaks: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Return the pairs ``(NN_i, NN_{i+1})`` of contiguous intervals.

    All of them, or, with ``breaks`` (bool, one per interval, True where the interval does not follow
    the one before it: a gap, intervals left out), those that do not cross a break.

    Parameters
    ----------
    nn : ndarray, shape (n,)
        NN intervals.
    breaks : array_like of bool, shape (n,), optional
        As above.

    Returns
    -------
    a, b : ndarray
        The first and second interval of each pair.
    """
    nn = as_array(nn, "nn")
    if nn.ndim != 1:
        raise InputError(f"Expected intervals of shape (n,), got {nn.shape}.")
    a, b = nn[:-1], nn[1:]
    mask = check_breaks(nn, breaks)
    if mask is None:
        return a, b
    keep = ~mask[1:]
    return a[keep], b[keep]


def check_breaks(nn: np.ndarray, breaks: Any) -> np.ndarray | None:
    """Return ``breaks`` as one bool per interval (None for none), the one check of such a mask.

    Parameters
    ----------
    nn : ndarray, shape (n,)
        NN intervals.
    breaks : array_like of bool, shape (n,), or None
        True where an interval does not follow the one before it.

    Returns
    -------
    ndarray of bool, shape (n,), or None
        The mask.

    Raises
    ------
    InputError
        For a mask of another shape or type.
    """
    if breaks is None:
        return None
    m, shape = as_array(breaks, "breaks"), as_array(nn, "nn").shape
    if m.shape != shape or len(shape) != 1 or m.dtype != bool:
        raise InputError(f"Expected `breaks` as one boolean per interval {shape}, got {m.dtype} {m.shape}.")
    return m


def hrv_nonlinear(nn_s: Any, *, breaks: Any = None) -> HrvNonlinear:
    """Poincaré SD1 and SD2, DFA alpha1 and sample entropy of NN intervals.

    Parameters
    ----------
    nn_s : array_like, shape (n,)
        NN intervals in seconds, artefacts corrected (:func:`hdtfusion.physio.clean_rr`); at least
        3. DFA needs at least ``2 * 16`` intervals and is NaN below.
    breaks : array_like of bool, shape (n,), optional
        True where an interval does not follow the one before it (see :func:`successive_pairs`).

    Returns
    -------
    HrvNonlinear
        The measures of the module docstring; equal to neurokit2's ``hrv_nonlinear`` on the same
        series within 1e-6 relative (tests/test_physio.py).
    """
    nn = 1000.0 * intervals(nn_s, "nn_s")
    if len(nn) < 3:
        raise InputError(f"hrv_nonlinear needs at least 3 NN intervals, got {len(nn)}.")
    a, b = successive_pairs(nn, breaks)
    if len(a) >= 2:
        sd1 = float(np.std((a - b) / math.sqrt(2.0), ddof=1))
        sd2 = float(np.std((a + b) / math.sqrt(2.0), ddof=1))
    else:
        sd1 = sd2 = math.nan
    return HrvNonlinear(
        sd1_ms=sd1,
        sd2_ms=sd2,
        sd1_sd2=sd1 / sd2 if sd2 > 0 else math.nan,
        dfa_alpha1=dfa(nn, DFA_SCALES),
        sample_entropy=sample_entropy(nn, SAMPEN_M, SAMPEN_R * float(np.std(nn, ddof=1))),
        n=len(nn),
    )


def dfa(x: np.ndarray, scales: tuple[int, ...]) -> float:
    """Return the DFA exponent of ``x`` over box sizes ``scales`` (see the module).

    NaN when the series is shorter than twice the largest box.
    """
    if len(x) < 2 * max(scales):
        return math.nan
    y = np.cumsum(x - x.mean())
    F = []
    for s in scales:
        starts = np.arange(0, len(y) - s, s // 2)
        boxes = y[starts[:, None] + np.arange(s)]
        t = np.arange(s, dtype=np.float64) - (s - 1) / 2.0  # centred: the least-squares line is direct
        slope = boxes @ t / float(t @ t)
        resid = boxes - boxes.mean(axis=1, keepdims=True) - slope[:, None] * t
        var = np.mean(resid * resid, axis=1)
        var = var[var > 1e-8 * var.max()] if var.max() > 0 else var[:0]
        if not var.size:
            return math.nan
        F.append(math.sqrt(float(var.mean())))
    ls, lf = np.log2(np.asarray(scales, dtype=np.float64)), np.log2(np.asarray(F))
    ls = ls - ls.mean()
    return float(ls @ (lf - lf.mean()) / (ls @ ls))


def sample_entropy(x: np.ndarray, m: int, r: float) -> float:
    """Sample entropy of ``x`` with template length ``m`` and tolerance ``r`` (see the module)."""
    n = len(x) - m  # templates of each length
    if n < 2 or not r > 0 or n > SAMPEN_MAX_N:
        return math.nan
    # column k of the first n templates of length m + 1: x[k : k + n] (the last one only for A)
    cols = [np.ascontiguousarray(x[k : k + n]) for k in range(m + 1)]
    B = A = 0  # pairs i < j, each counted once (the relation is symmetric)
    for i0 in range(0, n, 512):  # tiles of 512 rows by 8,192 templates from i0 on: memory O(1)
        i1 = min(n, i0 + 512)
        for j0 in range(i0, n, 8192):
            j1 = min(n, j0 + 8192)
            # Chebyshev distance <= r as every column's |difference| <= r, one 2-D pass a column
            close = np.abs(cols[0][i0:i1, None] - cols[0][None, j0:j1]) <= r
            for c in cols[1:m]:
                close &= np.abs(c[i0:i1, None] - c[None, j0:j1]) <= r
            if j0 == i0:
                k = min(i1, j1) - i0
                close[:, :k] &= np.triu(np.ones((i1 - i0, k), dtype=bool), 1)  # j > i only
            B += int(np.count_nonzero(close))
            close &= np.abs(cols[m][i0:i1, None] - cols[m][None, j0:j1]) <= r
            A += int(np.count_nonzero(close))
    if B == 0:
        return math.nan
    return math.inf if A == 0 else -math.log(A / B)
