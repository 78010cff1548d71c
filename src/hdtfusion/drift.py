r"""How fast an estimated transform moves: the drift of the inertial frame, fitted robustly.

The aligner's estimate :math:`T_k = (R_k, t_k)` at stamps :math:`s_k` follows the inertial
suit's frame as it drifts. :func:`estimate_drift` turns the series into two rates:

1. A reference from the early estimates (those in the first ``early_fraction`` of the time span,
   at least ``min_early`` of them): :math:`\bar t` the element-wise median of their translations,
   :math:`\bar R` the element-wise median of their rotation matrices projected onto SO(3). A median
   is moved by no single estimate, so an outlier among the first estimates (a markerless frame
   fitted to the wrong person, say) does not shift the reference.
2. The distances from it, :math:`d_k = \lVert t_k - \bar t \rVert` and
   :math:`\theta_k = \angle(\bar R^\top R_k)`, against :math:`\tau_k = s_k - s_0`.
3. ``bins`` equal spans of time, each summarised by the median :math:`\tau` and the median
   distance of its estimates (this bounds the cost and adds a second layer of robustness).
4. The Theil–Sen slope of the binned points (Theil 1950; Sen 1968): the median of
   :math:`(y_j - y_i) / (\tau_j - \tau_i)` over all pairs :math:`i < j`, with intercept
   :math:`\operatorname{median}(y - \text{slope}\,\tau)`. Its breakdown point is about 29 %: up to
   that share of the bins can be arbitrary without carrying the slope away.

``hdtfusion align``'s drift line, the demo's drift figures and
:meth:`hdtfusion.SequenceAlignment.drift` all use this function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validation import as_float_array
from .errors import InputError
from .fit import finite_rows
from .rotations import check_entries, project_to_so3, rotation_angle

__all__ = ["DriftEstimate", "estimate_drift", "theil_sen"]


@dataclass(frozen=True, repr=False)
class DriftEstimate:
    """Robust drift rates of a transform series (see :func:`estimate_drift`).

    Attributes
    ----------
    translation_mm_s, rotation_mrad_s : float
        The Theil–Sen slopes of the distance from the early reference (NaN with fewer than two
        bins).
    translation_offset_m, rotation_offset_rad : float
        Their intercepts at ``t_s = 0``.
    t_s : ndarray, shape (B,)
        Median time of each bin, seconds from the first estimate.
    translation_m, rotation_rad : ndarray, shape (B,)
        Median distance from the reference in each bin.
    n : int
        Number of estimates used.
    """

    translation_mm_s: float
    rotation_mrad_s: float
    translation_offset_m: float
    rotation_offset_rad: float
    t_s: np.ndarray
    translation_m: np.ndarray
    rotation_rad: np.ndarray
    n: int

    def __repr__(self) -> str:
        """Show the rates."""
        return (
            f"DriftEstimate(translation_mm_s={self.translation_mm_s:.4g}, rotation_mrad_s={self.rotation_mrad_s:.4g}, "
            f"n={self.n}, bins={self.t_s.size})"
        )


def theil_sen(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    r"""Fit the Theil–Sen line ``y ≈ slope * x + intercept``.

    The Theil–Sen line ``y ≈ slope * x + intercept``: the median of the pairwise slopes and the median residual.

    O(n²) memory: meant for a few hundred points.

    Parameters
    ----------
    x, y : ndarray, shape (n,)
        The points.

    Returns
    -------
    slope : float
        The median of the pairwise slopes.
    intercept : float
        The median of ``y - slope * x``.

    Examples
    --------
    >>> theil_sen(np.arange(6.0), np.array([0.0, 2, 4, 60, 8, 10]))
    (2.0, 0.0)
    """
    x, y = as_float_array(x, "x"), as_float_array(y, "y")
    if x.shape != y.shape or x.ndim != 1:
        raise InputError(f"Expected x and y of the same 1-D shape, got {x.shape} and {y.shape}.")
    i, j = np.triu_indices(x.size, k=1)
    dx = x[j] - x[i]
    ok = dx > 0
    if not ok.any():
        return math.nan, math.nan
    slope = float(np.median((y[j] - y[i])[ok] / dx[ok]))
    return slope, float(np.median(y - slope * x))


def _binned_medians(t: np.ndarray, values: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Median time and median of each column of ``values`` in ``bins`` equal spans of ``t`` (sorted)."""
    edges = np.linspace(t[0], t[-1], bins + 1)
    cut = np.searchsorted(t, edges[1:-1], side="right")
    tm, vm = [], []
    for seg_t, seg_v in zip(np.split(t, cut), np.split(values, cut)):
        if seg_t.size:
            tm.append(np.median(seg_t))
            vm.append(np.median(seg_v, axis=0))
    return np.asarray(tm), np.asarray(vm).reshape(len(tm), -1)


def estimate_drift(
    stamps: np.ndarray,
    rotations: np.ndarray,
    translations: np.ndarray,
    *,
    early_fraction: float = 0.1,
    min_early: int = 5,
    bins: int = 256,
) -> DriftEstimate:
    r"""Drift rates of a series of transforms, robust to outlying estimates (see the module).

    Parameters
    ----------
    stamps : array_like, shape (K,)
        Seconds, non-decreasing.
    rotations : array_like, shape (K, 3, 3)
        Rotation matrices; one with an entry beyond ±1 is an ``InputError``.
    translations : array_like, shape (K, 3)
        Metres. An estimate with a non-finite stamp, rotation or translation, or a translation
        beyond ±1e100 m, is left out (a step without an estimate).
    early_fraction : float
        Share of the time span whose estimates make the reference, in (0, 1].
    min_early : int
        At least this many estimates make the reference.
    bins : int
        Number of time spans the series is summarised in before the fit.

    Returns
    -------
    DriftEstimate

    Examples
    --------
    >>> t = np.arange(100.0)
    >>> tr = np.c_[0.002 * t, np.zeros(100), np.zeros(100)]
    >>> tr[0] = [1.8, 0, 0]                       # a wild first estimate
    >>> d = estimate_drift(t, np.broadcast_to(np.eye(3), (100, 3, 3)), tr)
    >>> round(d.translation_mm_s, 3), round(d.rotation_mrad_s, 3)
    (2.0, 0.0)
    """
    s = as_float_array(stamps, "stamps").ravel()
    R = as_float_array(rotations, "rotations")
    tr = as_float_array(translations, "translations")
    k = s.size
    if R.shape != (k, 3, 3) or tr.shape != (k, 3):
        raise InputError(
            f"Expected rotations (K, 3, 3) and translations (K, 3) with K = {k}, got {R.shape} and {tr.shape}."
        )
    check_entries(R, "rotations")  # (an unknown one, NaN, is left out below)
    ok = np.isfinite(s) & finite_rows(tr) & np.isfinite(R).all(axis=(1, 2))  # the fit's rule for a point
    s, R, tr = s[ok], R[ok], tr[ok]
    if s.size and np.any(np.diff(s) < 0):
        raise InputError("Expected non-decreasing stamps.")
    if not 0 < early_fraction <= 1:
        raise InputError(f"Expected early_fraction in (0, 1], got {early_fraction!r}.")
    if int(bins) < 2 or int(min_early) < 1:
        raise InputError(f"Expected bins >= 2 and min_early >= 1, got {bins!r} and {min_early!r}.")
    empty = np.empty(0)
    if s.size < 2:
        return DriftEstimate(math.nan, math.nan, math.nan, math.nan, empty, empty, empty, int(s.size))
    t = s - s[0]
    n_early = max(int(np.searchsorted(t, early_fraction * t[-1], side="right")), min(int(min_early), t.size))
    t_ref = np.median(tr[:n_early], axis=0)
    R_ref = project_to_so3(np.median(R[:n_early], axis=0))
    dist = np.linalg.norm(tr - t_ref, axis=1)
    angle = rotation_angle(np.broadcast_to(R_ref, R.shape), R)
    tb, vb = _binned_medians(t, np.c_[dist, angle], int(bins))
    slope_t, icpt_t = theil_sen(tb, vb[:, 0])
    slope_r, icpt_r = theil_sen(tb, vb[:, 1])
    return DriftEstimate(slope_t * 1e3, slope_r * 1e3, icpt_t, icpt_r, tb, vb[:, 0], vb[:, 1], int(s.size))
