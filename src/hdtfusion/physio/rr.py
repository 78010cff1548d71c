r"""Artefacts in RR intervals, found and corrected (after Lipponen & Tarvainen 2019).

With intervals :math:`RR_n` (s) and :math:`\Delta_n = RR_n - RR_{n-1}` (none for the first;
at either end of the series a criterion uses the neighbours that exist):

- **Thresholds.** :math:`Th_1(n) = 5.2\,QD(|\Delta|)` over the :data:`THRESHOLD_BEATS` beats
  around ``n`` (QD = half the inter-quartile range); :math:`\Delta^s = \Delta/Th_1`.
  :math:`\tilde{RR}` = the median of :data:`MEDIAN_BEATS` beats; :math:`M_n = RR_n - \tilde{RR}_n`,
  doubled where negative; :math:`Th_2 = 5.2\,QD(|M|)`, :math:`M^s = M/Th_2`. Both thresholds are
  at least :data:`MIN_THRESHOLD_S`, so a perfectly regular rhythm does not flag its own jitter.
- **Ectopic beat** (the beat between intervals ``n-1`` and ``n``, or ``n`` and ``n+1``, whichever
  pair sums nearer to :math:`2\tilde{RR}_n`): with :math:`S_{11} = \Delta^s_n`
  and :math:`S_{12}` the larger of :math:`\Delta^s_{n\pm1}` if :math:`S_{11} > 0`, else the smaller,
  :math:`S_{11} > 1 \wedge S_{12} < -c_1 S_{11} - c_2` or
  :math:`S_{11} < -1 \wedge S_{12} > -c_1 S_{11} + c_2` (:math:`c_1 = 0.13`, :math:`c_2 = 0.17`):
  a premature beat and its compensatory pause, or a late beat and the short interval after it.
- **Long or short interval** ``n``: :math:`|M^s_n| > 3`, or :math:`S_{21} = \Delta^s_n` beyond ±1
  with :math:`S_{22}` (the smaller of :math:`\Delta^s_{n+1}, \Delta^s_{n+2}` if :math:`S_{21} \ge 0`,
  else the larger) beyond ∓1. A long one is a **missed** beat when
  :math:`k = \operatorname{round}(RR_n/\tilde{RR}_n) \ge 2` and :math:`|RR_n/k - \tilde{RR}_n| < Th_2`,
  with at most :data:`MAX_MISSED` beats missed in a row (:math:`k \le 5`; a longer interval is a
  gap in the detection, not missed beats, and stays a long one);
  a short one is an **extra** beat when :math:`|RR_n + RR_{n+1} - \tilde{RR}_n| < Th_2`.

**Corrections keep the beats' timing** (the sum of the intervals is unchanged) wherever the
artefact allows: an ectopic pair becomes two intervals of half its length (the beat moved onto
the local rhythm), a missed beat's interval is split in ``k`` equal parts, an extra beat's two
intervals are merged. A long or short interval with no explanation is replaced by the local median.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .._validation import as_array
from ..errors import InputError
from ._checks import intervals
from .nonlinear import check_breaks

__all__ = [
    "KINDS",
    "MEDIAN_BEATS",
    "MIN_THRESHOLD_S",
    "THRESHOLD_BEATS",
    "RrCleaning",
    "breaks_after",
    "clean_rr",
]

#: Artefact kinds, in the order of :attr:`RrCleaning.kinds`' vocabulary.
KINDS = ("ectopic", "missed", "extra", "long", "short")
#: Beats in the window of the quartile-deviation thresholds.
THRESHOLD_BEATS = 91
#: Beats in the running median :math:`\tilde{RR}`.
MEDIAN_BEATS = 11
#: Beats a "missed" interval may hide at most: a longer run is a gap in the detection (the split
#: would make ``k`` intervals, so this also bounds the output's length, whatever the values).
MAX_MISSED = 4
#: Floor of both thresholds (s).
MIN_THRESHOLD_S = 0.01
_ALPHA = 5.2
_C1, _C2 = 0.13, 0.17


@dataclass(frozen=True)
class RrCleaning:
    """RR intervals with their artefacts found and corrected.

    Attributes
    ----------
    nn_s : numpy.ndarray
        The corrected (normal-to-normal) intervals, s. A missed beat adds intervals and an extra
        beat removes one, so the length can differ from the input's.
    artefacts : numpy.ndarray of int
        Indices into the input: for an ectopic beat the interval that ends on it, otherwise the
        interval that is missed (too long), extra (too short), long or short.
    kinds : tuple of str
        One of :data:`KINDS` per artefact.
    breaks : numpy.ndarray of bool or None
        With :func:`clean_rr`'s ``breaks``: one per NN interval, True on the first of each run of
        contiguous intervals after a break (what the HRV functions take as their ``breaks``);
        None when the series has no break.
    """

    nn_s: np.ndarray
    artefacts: np.ndarray
    kinds: tuple[str, ...]
    breaks: np.ndarray | None = None

    def count(self, kind: str) -> int:
        """How many artefacts of ``kind``.

        Parameters
        ----------
        kind : str
            One of :data:`KINDS`.

        Returns
        -------
        int
            The count.
        """
        return sum(k == kind for k in self.kinds)

    def __repr__(self) -> str:
        """Show the count of each kind of artefact."""
        found = ", ".join(f"{k} {self.count(k)}" for k in KINDS if self.count(k)) or "none"
        return f"RrCleaning({len(self.nn_s)} NN intervals; artefacts: {found})"


def _qd(x: np.ndarray) -> np.ndarray:
    """Half the inter-quartile range of ``x`` over :data:`THRESHOLD_BEATS` centred beats."""
    if len(x) <= THRESHOLD_BEATS:
        q1, q3 = np.percentile(x, [25, 75])
        return np.full(len(x), 0.5 * (q3 - q1))
    half = THRESHOLD_BEATS // 2
    windows = sliding_window_view(x, THRESHOLD_BEATS)
    q1, q3 = np.percentile(windows, [25, 75], axis=1)
    qd = 0.5 * (q3 - q1)
    return np.concatenate((np.full(half, qd[0]), qd, np.full(half, qd[-1])))


def _running_median(x: np.ndarray) -> np.ndarray:
    """Return the running median of the beats centred on each.

    Median of the :data:`MEDIAN_BEATS` beats centred on each, fewer at the ends (padding with
    the end value would make an artefact at the end its own reference).
    """
    half = MEDIAN_BEATS // 2
    pad = np.concatenate((np.full(half, np.nan), x, np.full(half, np.nan)))
    ordered = np.sort(sliding_window_view(pad, MEDIAN_BEATS), axis=1)  # NaN sort last
    k = np.count_nonzero(np.isfinite(ordered), axis=1)
    rows = np.arange(len(x))
    return 0.5 * (ordered[rows, (k - 1) // 2] + ordered[rows, k // 2])


def _neighbour(x: np.ndarray, a: int, b: int, larger: np.ndarray) -> np.ndarray:
    """Per ``n``: the larger (where ``larger``) or smaller of ``x[n+a]`` and ``x[n+b]``.

    Past either end of the series only the one inside counts (NaN where neither is).
    """
    pad = np.concatenate((np.full(2, np.nan), x, np.full(2, np.nan)))
    u, v = pad[2 + a : 2 + a + len(x)], pad[2 + b : 2 + b + len(x)]
    return np.where(larger, np.fmax(u, v), np.fmin(u, v))


def breaks_after(kept: Any) -> np.ndarray | None:
    """Return the breaks of the intervals kept of a series: where one follows an interval left out.

    Parameters
    ----------
    kept : array_like of bool, shape (m,)
        True for each interval of a series that is kept (False: left out, a gap).

    Returns
    -------
    numpy.ndarray of bool, shape (kept.sum(),), or None
        One per kept interval, True where the interval before it was left out: the ``breaks`` of
        :func:`clean_rr` and the HRV functions for the kept intervals. None when none is left out.

    Raises
    ------
    InputError
        If ``kept`` is not a 1-D array of booleans.
    """
    k = as_array(kept, "kept")
    if k.ndim != 1 or k.dtype != bool:
        raise InputError(f"Expected `kept` as one boolean per interval (n,), got {k.dtype} {k.shape}.")
    return None if k.all() else np.r_[False, ~k[:-1]][k]


def clean_rr(rr_s: Any, *, breaks: Any = None) -> RrCleaning:
    """Find ectopic, missed, extra, long and short beats in RR intervals and correct them.

    Parameters
    ----------
    rr_s : array_like, shape (m,)
        Successive RR intervals in seconds, each in [0.0001, 5) s (from :func:`r_peaks` or the
        strap's own RR values). Fewer than 5 are returned unchanged.
    breaks : array_like of bool, shape (m,), optional
        True where an interval does not follow the one before it (a gap in the recording,
        intervals left out). Each run of contiguous intervals is then cleaned on its own, as a
        series of its own (a run of fewer than 5 is kept unchanged), so that no interval is judged
        against the rhythm on the other side of a gap; the result's ``breaks`` marks the runs in
        the NN series.

    Returns
    -------
    RrCleaning
        ``nn_s``, ``artefacts`` and ``kinds``; the method is in the module docstring.

    Raises
    ------
    InputError
        If ``rr_s`` is not a 1-D array of seconds, or ``breaks`` is not one bool per interval.

    Notes
    -----
    The thresholds adapt to the series' own variability, so a rhythm made of alternating
    ectopic beats (bigeminy) sets them high and is left as it is: it is no artefact of the
    recording but the rhythm. Such a series is not normal-sinus HRV, whatever the numbers say.
    """
    rr = intervals(rr_s, "rr_s")
    mask = check_breaks(rr, breaks)
    starts: list[int] = [] if mask is None else (np.flatnonzero(mask[1:]) + 1).tolist()
    if not starts:
        return _clean(rr)
    nn: list[np.ndarray] = []
    artefacts: list[np.ndarray] = []
    kinds: list[str] = []
    marks: list[bool] = []
    for a, b in zip([0, *starts], [*starts, len(rr)]):
        run = _clean(rr[a:b])
        nn.append(run.nn_s)
        artefacts.append(run.artefacts + a)
        kinds += run.kinds
        marks += [a > 0] + [False] * (len(run.nn_s) - 1)
    return RrCleaning(np.concatenate(nn), np.concatenate(artefacts), tuple(kinds), np.array(marks))


def _clean(rr: np.ndarray) -> RrCleaning:
    """:func:`clean_rr` of one run of contiguous intervals, already checked."""
    m = len(rr)
    if m < 5:
        return RrCleaning(rr.copy(), np.zeros(0, dtype=np.int64), ())
    med, th2, ectopic, odd = _detect(rr)
    kind_at: dict[int, str] = {}
    parts: dict[int, int] = {}
    used = np.zeros(m, dtype=bool)
    _classify_ectopic(rr, med, ectopic, kind_at, used)
    _classify_odd(rr, med, th2, odd, kind_at, parts, used)
    out = _corrected(rr, med, kind_at, parts)
    idx = np.array(sorted(kind_at), dtype=np.int64)
    return RrCleaning(np.array(out), idx, tuple(kind_at[i] for i in idx))


def _detect(rr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return the running median, the second threshold, and the candidates.

    Ectopic beats (by the successive differences and their neighbours) and odd intervals (missed, extra,
    long, short).
    """
    d = np.diff(rr)
    th1 = np.maximum(_ALPHA * _qd(np.abs(d)), MIN_THRESHOLD_S)
    ds = np.concatenate(([np.nan], d / th1))  # no difference before the first interval
    med = _running_median(rr)
    mrr = rr - med
    mrr[mrr < 0] *= 2.0
    th2 = np.maximum(_ALPHA * _qd(np.abs(mrr)), MIN_THRESHOLD_S)
    ms = mrr / th2
    s12 = _neighbour(ds, -1, 1, ds > 0)
    ectopic = ((ds > 1) & (s12 < -_C1 * ds - _C2)) | ((ds < -1) & (s12 > -_C1 * ds + _C2))
    s22 = _neighbour(ds, 1, 2, ds < 0)
    odd = (np.abs(ms) > 3) | ((ds > 1) & (s22 < -1)) | ((ds < -1) & (s22 > 1))
    return med, th2, ectopic, odd


def _classify_ectopic(rr: np.ndarray, med: np.ndarray, ectopic: np.ndarray, kind_at: dict, used: np.ndarray) -> None:
    """Mark the interval pair around each ectopic beat (``kind_at[first] = "ectopic"``)."""
    m = len(rr)
    for k in np.flatnonzero(ectopic).tolist():
        # the beat between intervals k-1 and k, or (when k is the early interval itself, as its
        # neighbours can make it look) between k and k+1: the pair whose sum is nearer two beats
        pairs = [a for a in (k - 1, k) if a >= 0 and a + 1 < m and not used[a : a + 2].any()]
        if pairs:
            a = min(pairs, key=lambda a: abs(rr[a] + rr[a + 1] - 2.0 * med[k]))
            kind_at[a] = "ectopic"
            used[a : a + 2] = True


def _classify_odd(
    rr: np.ndarray, med: np.ndarray, th2: np.ndarray, odd: np.ndarray, kind_at: dict, parts: dict, used: np.ndarray
) -> None:
    """Name each odd interval not already taken.

    Missed (``parts`` beats in one), long, extra (with the next, one beat split in two) or short.
    """
    m = len(rr)
    for n in np.flatnonzero(odd).tolist():
        if used[n]:
            continue
        if rr[n] > med[n]:
            k = round(rr[n] / med[n])
            if 2 <= k <= MAX_MISSED + 1 and abs(rr[n] / k - med[n]) < th2[n]:
                kind_at[n], parts[n] = "missed", k
            else:
                kind_at[n] = "long"
            used[n] = True
        elif n + 1 < m and not used[n + 1] and abs(rr[n] + rr[n + 1] - med[n]) < th2[n]:
            kind_at[n] = "extra"
            used[n : n + 2] = True
        else:
            kind_at[n] = "short"
            used[n] = True


def _corrected(rr: np.ndarray, med: np.ndarray, kind_at: dict, parts: dict) -> list[float]:
    """Return the NN series with the artefacts corrected.

    The NN series: an ectopic pair as two mean intervals, a missed one split, an extra pair
    joined, a long or short one replaced by the running median.
    """
    out: list[float] = []
    n, m = 0, len(rr)
    while n < m:
        kind = kind_at.get(n)
        if kind in ("ectopic", "extra"):
            out += [0.5 * (rr[n] + rr[n + 1])] * 2 if kind == "ectopic" else [rr[n] + rr[n + 1]]
            n += 2
            continue
        if kind == "missed":
            out += [rr[n] / parts[n]] * parts[n]
        elif kind in ("long", "short"):
            out.append(float(med[n]))
        else:
            out.append(float(rr[n]))
        n += 1
    return out
