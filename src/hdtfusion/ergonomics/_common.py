"""What RULA, REBA and the zones share.

Band rules of the parts both score, the checks of their inputs, the time-based rules, and working in
blocks.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import as_array, as_float_array, check_positive, shown
from ..errors import InputError
from ._tables import ABDUCTION_DEG

__all__ = ["MIN_POSTURE_S", "RAPID_CHANGE_DEG", "RAPID_CHANGE_S", "trailing_span"]


def table_index(value: Any, name: str, high: int, *, clip: bool = False) -> np.ndarray:
    """0-based table index of integer scores in 1..high (with ``clip``, higher scores use the last)."""
    v = as_array(value, name)
    if v.size and not np.issubdtype(v.dtype, np.integer):
        if v.dtype.kind not in "fb" or not np.all(np.isfinite(v)) or not np.all(v == np.round(v)):
            raise InputError(f"Expected integer `{name}` scores, got {np.asarray(value).ravel()[:5].tolist()}.")
        v = v.astype(np.int64)
    if v.size and (v.min() < 1 or (not clip and v.max() > high)):
        bad = v[(v < 1) | ((v > high) & (not clip))].ravel()[:5].tolist()
        raise InputError(f"Expected `{name}` in 1..{high}{'+' if clip else ''}, got {bad}.")
    return np.minimum(v, high).astype(np.int64, copy=False) - 1


def look_up(table: np.ndarray, *indices: np.ndarray) -> np.ndarray:
    """Return ``table`` at the 0-based :func:`table_index` arrays, which must broadcast together."""
    try:
        idx = np.broadcast_arrays(*indices)
    except ValueError:
        raise InputError(
            f"Expected scores that broadcast together, got shapes {[np.shape(i) for i in indices]}."
        ) from None
    return table[tuple(idx)]


# --- part scores from angles ----------------------------------------------------------------------------
def all_finite(*arrays: np.ndarray) -> np.ndarray:
    ok = np.ones(np.shape(arrays[0]), dtype=bool)
    for a in arrays:
        ok &= np.isfinite(a)
    return ok


def upper_arm_score(flex: np.ndarray, abd: np.ndarray, shoulder_raised: bool, supported: bool) -> np.ndarray:
    """Return the upper-arm score, the same bands and adjustments in RULA and REBA, within 1..6."""
    s = np.where(flex > 90, 4, np.where(flex > 45, 3, np.where((flex > 20) | (flex < -20), 2, 1)))
    s = s + (abd > ABDUCTION_DEG) + int(shoulder_raised) - int(supported)  # NaN compares false
    return np.clip(s, 1, 6)


def lower_arm_score(elbow: np.ndarray) -> np.ndarray:
    # the lower arm's flexion from the upper arm is the elbow's: 60-100 degrees is the best band
    return np.where((elbow >= 60) & (elbow <= 100), 1, 2)


def check_stamps(stamps: Any, n: int) -> np.ndarray | None:
    if stamps is None:
        return None
    s = as_float_array(stamps, "stamps").ravel()
    if s.shape != (n,) or not np.all(np.isfinite(s)) or np.any(np.diff(s) < 0):
        raise InputError(f"Expected {n} finite, non-decreasing stamps, got shape {s.shape}.")
    return s


#: A posture counts as taken only when it lasts this long (seconds); shorter changes are merged into
#: the posture before them (a tracker's noise at a band edge is not a repeated action).
MIN_POSTURE_S = 0.5


def _debounce(key: np.ndarray, stamps: np.ndarray, min_s: float) -> np.ndarray:
    """``key`` with every run shorter than ``min_s`` seconds replaced by the last longer run before it."""
    T = key.size
    change = np.r_[True, key[1:] != key[:-1]]
    starts = np.flatnonzero(change)
    ends = np.r_[starts[1:], T]
    stable = stamps[np.minimum(ends, T - 1)] - stamps[starts] >= min_s
    stable[0] = True
    last_stable = np.maximum.accumulate(np.where(stable, np.arange(starts.size), 0))
    return np.repeat(key[starts][last_stable], ends - starts)


def held_or_repeated(
    key: np.ndarray, stamps: np.ndarray, *, held_s: float = 60.0, per_min: int = 4, min_s: float = MIN_POSTURE_S
) -> np.ndarray:
    """Tell, per frame, whether a posture is held or repeated.

    Per frame: the posture ``key`` (an int code per frame) has been held for more than ``held_s``
    seconds without a change, or has started ``per_min`` or more times within the last minute
    (postures lasting less than ``min_s`` seconds are not counted as changes).
    """
    T = key.size
    out = np.zeros(T, dtype=bool)
    if T == 0:
        return out
    key = _debounce(key, stamps, min_s)
    change = np.r_[True, key[1:] != key[:-1]]
    starts = np.flatnonzero(change)
    run_start = stamps[starts][np.cumsum(change) - 1]
    out |= stamps - run_start > held_s
    # starts of the same posture within the last 60 s (counted at each frame)
    for code in np.unique(key[starts]):
        t = stamps[starts[key[starts] == code]]
        here = key == code
        lo = np.searchsorted(t, stamps[here] - 60.0, side="left")
        hi = np.searchsorted(t, stamps[here], side="right")
        out[here] |= hi - lo >= per_min
    return out


#: REBA's rapid large change: the trunk flexion spans more than this (degrees) within ...
RAPID_CHANGE_DEG = 45.0
#: ... this many seconds before a frame (the frame included).
RAPID_CHANGE_S = 1.0


def trailing_span(values: Any, stamps: Any, window_s: float) -> np.ndarray:
    r"""Per frame, the range of the finite values within the trailing window of ``window_s`` seconds.

    .. math:: s_i = \max_{j \in W_i} v_j - \min_{j \in W_i} v_j,
        \quad W_i = \{ j \le i : t_i - t_j \le \text{window\_s},\ v_j \text{ finite} \}

    (0 where :math:`W_i` is empty). The window follows the stamps, so a gap in them or a missing value
    never invents a change. Cost :math:`O(T \log w)` with :math:`w` the most frames in one window
    (a sparse table of maxima and minima over runs of :math:`2^k` frames).

    Parameters
    ----------
    values : array_like, shape (T,)
        The series (NaN = missing).
    stamps : array_like, shape (T,)
        Seconds, finite and non-decreasing.
    window_s : float
        The window's length in seconds, >= 0.

    Returns
    -------
    ndarray, shape (T,)
        :math:`s_i`, in the values' unit.

    Examples
    --------
    >>> trailing_span([0.0, 50.0, np.nan, 10.0], [0.0, 0.5, 1.0, 2.0], 1.0).tolist()
    [0.0, 50.0, 50.0, 0.0]
    """
    v = as_float_array(values, "values").ravel()
    st = check_stamps(stamps, v.size)
    if st is None or isinstance(window_s, bool) or not isinstance(window_s, (int, float)):
        raise InputError(f"Expected stamps and a finite window_s >= 0, got window_s={shown(window_s)}.")
    window_s = check_positive(window_s, "window_s", allow_zero=True)
    T = v.size
    if T == 0:
        return np.zeros(0)
    first = np.searchsorted(st, st - window_s, side="left")  # the first frame of each window
    length = np.arange(T) - first + 1
    hi, lo = np.where(np.isnan(v), -np.inf, v), np.where(np.isnan(v), np.inf, v)
    k = np.floor(np.log2(length)).astype(np.int64)
    span_hi, span_lo = hi.copy(), lo.copy()  # level 0: runs of one frame
    out_hi, out_lo = np.full(T, -np.inf), np.full(T, np.inf)
    idx = np.arange(T)
    level, run = 0, 1
    while True:
        at = k == level  # windows whose length is in [2^level, 2^(level+1)): two runs of 2^level cover them
        if at.any():
            i = idx[at]
            out_hi[at] = np.maximum(span_hi[first[at]], span_hi[i - run + 1])
            out_lo[at] = np.minimum(span_lo[first[at]], span_lo[i - run + 1])
        if run * 2 > length.max():
            break
        span_hi = np.maximum(span_hi[:-run], span_hi[run:])  # runs of 2 run frames, starting at each frame
        span_lo = np.minimum(span_lo[:-run], span_lo[run:])
        span_hi = np.r_[span_hi, np.full(run, -np.inf)]
        span_lo = np.r_[span_lo, np.full(run, np.inf)]
        level, run = level + 1, run * 2
    span = out_hi - out_lo
    return np.where(np.isfinite(span), span, 0.0)


def check_override(value: Any, name: str, T: int, high: int) -> np.ndarray:
    """Return a time-based score given by the caller: integers 0..high, one or one per frame."""
    v = as_float_array(value, name)
    if v.shape not in ((), (T,)) or not np.all((v == np.round(v)) & (v >= 0) & (v <= high)):
        raise InputError(f"Expected `{name}` of integers 0-{high}, one or {T}, got {np.ravel(v)[:5].tolist()}.")
    return np.broadcast_to(v.astype(np.int64), (T,))


def check_wrist(value: Any, T: int) -> np.ndarray:
    """Return the caller's wrist angles (degrees): one or one per frame, NaN for none, never infinite."""
    v = as_float_array(value, "wrist")
    if v.shape not in ((), (T,)) or np.isinf(v).any():
        raise InputError(f"Expected `wrist` in degrees (NaN for none), one or {T}, got {np.ravel(v)[:5].tolist()}.")
    return np.broadcast_to(v, (T,))


def check_load(value: Any) -> float:
    """Check a load in kilograms: a finite real number >= 0.

    A load in kilograms: a finite real number >= 0 (NaN scored the heaviest band before, a negative load none).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"Expected `load_kg` as a number of kilograms, got {value!r}.")
    return check_positive(value, "load_kg", allow_zero=True)


#: The level of a frame that could not be scored (a joint missing) in RULA's action levels, REBA's
#: risk levels and the ISO 11226 zones: every real level is >= 0 (REBA's 0 is "negligible").
NOT_SCORED = -1

#: Frames per block of a long series.
BLOCK = 8192


def blocks(T: int) -> list[tuple[int, int]]:
    """``(start, stop)`` of the blocks of :data:`BLOCK` frames that cover ``T`` frames.

    Working in blocks keeps the temporaries in the processor's cache and out of fresh memory pages.
    """
    return [(i, min(i + BLOCK, T)) for i in range(0, T, BLOCK)] or [(0, 0)]


def sided(right: np.ndarray, left_part: np.ndarray, right_part: np.ndarray) -> tuple[np.ndarray, ...]:
    """Return a sided part as its fields are ordered: the worse side's (``right`` true: the right), left, right."""
    return np.where(right, right_part, left_part), left_part, right_part


def write_scored(out: np.ndarray, parts: tuple[np.ndarray, ...], oks: tuple[np.ndarray, ...]) -> None:
    """Each part into its row of ``out``, 0 where it could not be computed (its ``ok`` false)."""
    for row, x, ok in zip(out, parts, oks, strict=True):
        np.multiply(x, ok, out=row)


def time_in_levels(levels: Any, stamps: Any, *, scored: Any = None) -> dict[int, tuple[float, float]]:
    """Seconds and share of the scored time spent at each level of a per-frame series.

    Parameters
    ----------
    levels : array_like of int, shape (T,)
        A level per frame.
    stamps : array_like, shape (T,)
        Seconds, finite and non-decreasing. Each frame counts until the next one's stamp (the last
        frame for the median frame interval), so the seconds of all frames add up to the recording's
        duration plus one frame.
    scored : array_like of bool, shape (T,), optional
        The frames that could be scored. Default ``levels >= 0``: RULA's action levels, REBA's risk
        levels and the ISO 11226 zones are :data:`~hdtfusion.ergonomics.NOT_SCORED` (-1) where a
        frame could not be scored, so a plain call on any of them is right (REBA's 0, "negligible",
        counts). ``scores.time_in_levels(stamps)`` does the same on a score result.

    Returns
    -------
    dict
        ``{level: (seconds, share)}`` over the scored frames, the shares of the scored time (they
        add up to 1). The time of the frames not scored is the rest of the duration
        (:func:`unscored_seconds`).

    Examples
    --------
    >>> time_in_levels([1, 1, 2, 2], [0.0, 1.0, 2.0, 3.0])
    {1: (2.0, 0.5), 2: (2.0, 0.5)}
    >>> time_in_levels([-1, 0, 2, 2], [0.0, 1.0, 2.0, 3.0])
    {0: (1.0, 0.3333333333333333), 2: (2.0, 0.6666666666666666)}
    """
    lv, dur, counted = _frame_seconds(levels, stamps, scored)
    total = float(dur[counted].sum())
    out: dict[int, tuple[float, float]] = {}
    for level in np.unique(lv[counted]).tolist():
        sec = float(dur[counted & (lv == level)].sum())
        out[int(level)] = (sec, sec / total if total > 0 else float("nan"))
    return out


def unscored_seconds(levels: Any, stamps: Any, *, scored: Any = None) -> float:
    """Return the seconds of the frames that :func:`time_in_levels` leaves out (same arguments).

    Parameters
    ----------
    levels : array_like of int, shape (T,)
        The levels per frame.
    stamps : array_like, shape (T,)
        Their stamps, seconds.
    scored : array_like of bool, shape (T,), optional
        Which frames were scored.

    Returns
    -------
    float
        Seconds.
    """
    _, dur, counted = _frame_seconds(levels, stamps, scored)
    return float(dur[~counted].sum())


def _frame_seconds(levels: Any, stamps: Any, scored: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the levels, each frame's seconds and the scored mask, checked."""
    lv = as_array(levels, "levels").ravel()
    integral = lv.dtype.kind in "iub" or (
        lv.dtype.kind == "f" and bool(np.all(np.isfinite(lv))) and bool(np.all(lv == np.round(lv)))
    )
    if lv.size and not integral:
        raise InputError(f"Expected integer levels, got {lv.dtype} ({lv[:3].tolist()}...).")
    st = as_float_array(stamps, "stamps").ravel()
    if lv.shape != st.shape:
        raise InputError(f"Expected levels and stamps of the same length, got {lv.shape} and {st.shape}.")
    if st.size and (not np.all(np.isfinite(st)) or np.any(np.diff(st) < 0)):
        raise InputError("Expected finite, non-decreasing stamps.")
    if scored is None:
        counted = lv >= 0
    else:
        counted = np.asarray(scored)
        if counted.dtype != np.bool_ or counted.shape != lv.shape:
            raise InputError(
                f"Expected `scored` as {lv.shape[0]} booleans, got {counted.dtype} of shape {counted.shape}."
            )
    dt = np.diff(st)
    last = float(np.median(dt)) if dt.size else 0.0
    return lv, np.r_[dt, last] if st.size else st, counted


class ScoredLevels:
    """What RULA's and REBA's results share: which frames were scored, and their table of levels.

    A subclass names its final score (:attr:`_SCORE`, 0 where not scored) and its level field
    (:attr:`_LEVEL`, :data:`NOT_SCORED` there).
    """

    _SCORE = ""
    _LEVEL = ""

    @property
    def scored(self) -> np.ndarray:
        """Which frames could be scored (every joint the score needs was there)."""
        return getattr(self, self._SCORE) > 0

    def time_in_levels(self, stamps: Any) -> dict[int, tuple[float, float]]:
        """Return the seconds and share of the scored time at each level (:func:`time_in_levels`).

        Parameters
        ----------
        stamps : array_like, shape (T,)
            Seconds.

        Returns
        -------
        dict
            ``{level: (seconds, share)}``; the shares add up to 1.
        """
        return time_in_levels(getattr(self, self._LEVEL), stamps)
