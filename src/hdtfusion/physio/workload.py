r"""What a heart rate means for the work: the relative heart rate and the cardiovascular load.

Occupational physiology judges physical workload by the share of the heart-rate reserve in use
(Karvonen, Kentala and Mustala 1957):

.. math::

    \%HRR = 100\,\frac{HR - HR_{rest}}{HR_{max} - HR_{rest}},

0 % at rest and 100 % at the maximal heart rate. Its mean over a shift is the **cardiovascular
load**; a mean of about 30 % HRR is the usual limit for an eight-hour working day (Rodahl 1989,
*The physiology of work*; Wu and Wang 2002), since heavier work cannot be sustained for a shift.
The measure describes the strain of the work on the heart: heat, stress and posture raise it
too, so it says how hard the day was for this person, not why.

- :math:`HR_{rest}`: a setting, or by default the lowest median heart rate over 5 minutes of the
  recording, or of the session so far live (:func:`resting_heart_rate`,
  :class:`RestingHeartRate`): the calmest 5 minutes of a shift, higher than a true resting rate
  measured lying down, so the %HRR of the work comes out a little low.
- :math:`HR_{max}`: a setting, or from the age by Tanaka, Monahan and Seals (2001),
  :math:`HR_{max} = 208 - 0.7\,\mathrm{age}` (:func:`max_heart_rate`); without either, the
  relative heart rate is not computed.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from .._validation import as_float_array, check_positive, check_stamp
from ..errors import InputError

__all__ = [
    "CVL_LIMIT_PCT",
    "REST_WINDOW_S",
    "RestingHeartRate",
    "cardiovascular_load",
    "heart_rate_ends",
    "max_heart_rate",
    "relative_heart_rate",
    "resting_heart_rate",
]

#: The usual limit of the cardiovascular load (mean %HRR) for an eight-hour working day.
CVL_LIMIT_PCT = 30.0
#: The span over which the resting heart rate is the lowest median (s).
REST_WINDOW_S = 300.0


def _bpm(value: Any, name: str) -> float:
    """Return a heart rate in beats per minute, in (0, 300]."""
    x = check_positive(value, name)
    if x > 300.0:
        raise InputError(f"Expected `{name}` in beats per minute (at most 300), got {x!r}.")
    return x


def relative_heart_rate(hr_bpm: Any, *, hr_rest: float, hr_max: float) -> np.ndarray:
    r"""Return the share of the heart-rate reserve in use, :math:`100 (HR - HR_{rest}) / (HR_{max} - HR_{rest})`.

    Parameters
    ----------
    hr_bpm : array_like
        Heart rates, beats per minute (NaN where not known).
    hr_rest : float
        The resting heart rate (:func:`resting_heart_rate`), beats per minute.
    hr_max : float
        The maximal heart rate (:func:`max_heart_rate`), beats per minute, above ``hr_rest``.

    Returns
    -------
    ndarray
        %HRR, the shape of ``hr_bpm``; below 0 under the resting rate (not clipped), NaN where the
        heart rate is.

    Examples
    --------
    >>> relative_heart_rate([60.0, 100.0, 180.0], hr_rest=60.0, hr_max=180.0).round(2).tolist()
    [0.0, 33.33, 100.0]
    """
    rest, top = _bpm(hr_rest, "hr_rest"), _bpm(hr_max, "hr_max")
    if not top > rest:
        raise InputError(f"Expected `hr_max` above `hr_rest`, got {top!r} and {rest!r}.")
    hr = as_float_array(hr_bpm, "hr_bpm")
    if np.isinf(hr).any() or (hr < 0).any():
        raise InputError("Expected `hr_bpm` as heart rates >= 0 (NaN where not known).")
    return 100.0 * (hr - rest) / (top - rest)


def max_heart_rate(age_years: float) -> float:
    """Return the age-predicted maximal heart rate, ``208 - 0.7 age`` (Tanaka, Monahan and Seals 2001).

    Parameters
    ----------
    age_years : float
        Age in years, 10 to 100.

    Returns
    -------
    float
        Beats per minute.

    Examples
    --------
    >>> max_heart_rate(40)
    180.0
    """
    age = check_positive(age_years, "age_years")
    if not 10.0 <= age <= 100.0:
        raise InputError(f"Expected `age_years` between 10 and 100, got {age!r}.")
    return 208.0 - 0.7 * age


class RestingHeartRate:
    r"""The resting heart rate of a stream so far: the lowest median over a trailing span of ``window_s``.

    Fed one heart rate at a time (a live session's HRV windows, or a recording's), it keeps the
    values of the last :math:`w` seconds; from the first sample on which the stream has lasted
    :math:`w`, the median of the finite values in :math:`(t_i - w, t_i]` is a candidate, and
    :attr:`value` is the lowest so far (NaN before). :func:`resting_heart_rate` is this over a
    whole recording.

    Parameters
    ----------
    window_s : float
        :math:`w`, seconds (default :data:`REST_WINDOW_S`, 5 minutes).
    """

    def __init__(self, window_s: float = REST_WINDOW_S) -> None:
        self.window_s = check_positive(window_s, "window_s")
        self._recent: deque[tuple[float, float]] = deque()
        self._t0 = math.nan
        self._last = -math.inf
        #: The lowest trailing median so far, beats per minute (NaN before a whole span).
        self.value = math.nan

    def push(self, stamp: float, hr_bpm: float) -> float:
        """Take one heart rate (NaN where not known) at ``stamp`` (s, not going back); the value so far.

        Parameters
        ----------
        stamp : float
            Seconds.
        hr_bpm : float
            Beats per minute, or NaN.

        Returns
        -------
        float
            :attr:`value`.
        """
        t, hr = check_stamp(stamp), float(hr_bpm)
        if t < self._last:
            raise InputError(f"Expected stamps that do not go back, got {t!r} after {self._last!r}.")
        self._last = t
        if math.isnan(self._t0):
            self._t0 = t
        recent = self._recent
        recent.append((t, hr))
        while recent and recent[0][0] <= t - self.window_s:  # (at 1e300 s, t - w is t: all go)
            recent.popleft()
        if t - self._t0 >= self.window_s:
            known = [v for _, v in recent if math.isfinite(v)]
            if known:
                median = float(np.median(known))
                self.value = median if not median >= self.value else self.value
        return self.value


def heart_rate_ends(
    *, hr_rest: float | None = None, hr_max: float | None = None, age: float | None = None
) -> tuple[float | None, float | None]:
    """Return the relative heart rate's ends as set: ``(hr_rest, hr_max)``, ``hr_max`` from ``age`` when not given.

    The one check of the settings (a command's options, a session file's): each heart rate in
    (0, 300] bpm, the age between 10 and 100, and the maximum above the resting rate when both are
    known. None where not set (the resting rate then comes from the data).

    Parameters
    ----------
    hr_rest, hr_max : float, optional
        Beats per minute.
    age : float, optional
        Years, for ``hr_max`` by :func:`max_heart_rate` when it is not given.

    Returns
    -------
    (float or None, float or None)
        As above.

    Examples
    --------
    >>> heart_rate_ends(hr_rest=60, age=40)
    (60.0, 180.0)
    """
    rest = None if hr_rest is None else _bpm(hr_rest, "hr_rest")
    top = _bpm(hr_max, "hr_max") if hr_max is not None else (max_heart_rate(age) if age is not None else None)
    if rest is not None and top is not None and not top > rest:
        raise InputError(f"Expected `hr_max` above `hr_rest`, got {top!r} and {rest!r}.")
    return rest, top


def resting_heart_rate(hr_bpm: Any, stamps: Any, *, window_s: float = REST_WINDOW_S) -> float:
    r"""Return the lowest median heart rate over ``window_s`` seconds of a recording.

    Over every trailing span :math:`(t_i - w, t_i]` that ends at a sample at least :math:`w` after
    the first, the median of the finite heart rates in it; the lowest of those medians
    (:class:`RestingHeartRate`, the rule a live session follows). NaN when the recording is
    shorter than ``window_s`` or holds no heart rate.

    Parameters
    ----------
    hr_bpm : array_like, shape (n,)
        Heart rates, beats per minute (NaN where not known), at ``stamps``.
    stamps : array_like, shape (n,)
        Seconds, non-decreasing.
    window_s : float
        :math:`w`, seconds (default :data:`REST_WINDOW_S`, 5 minutes).

    Returns
    -------
    float
        Beats per minute.

    Examples
    --------
    >>> t = np.arange(0.0, 1200.0, 5.0)
    >>> resting_heart_rate(np.where(t < 600, 90.0, 65.0), t)
    65.0
    """
    hr = as_float_array(hr_bpm, "hr_bpm").ravel()
    t = as_float_array(stamps, "stamps").ravel()
    if hr.shape != t.shape:
        raise InputError(f"Expected a stamp per heart rate, got {hr.shape} and {t.shape}.")
    if t.size and (not np.isfinite(t).all() or (np.diff(t) < 0).any()):
        raise InputError("Expected finite, non-decreasing stamps.")
    rest = RestingHeartRate(window_s)
    for stamp, value in zip(t.tolist(), hr.tolist()):
        rest.push(stamp, value)
    return rest.value


def cardiovascular_load(hrr_pct: Any) -> float:
    """Return the mean %HRR of the known values: the cardiovascular load (NaN when none is known).

    Compare it with :data:`CVL_LIMIT_PCT` (30 %), the usual limit for an eight-hour day.

    Parameters
    ----------
    hrr_pct : array_like
        %HRR values (:func:`relative_heart_rate`), NaN where not known, at an even cadence.

    Returns
    -------
    float
        Percent of the heart-rate reserve.

    Examples
    --------
    >>> cardiovascular_load([20.0, 40.0, float("nan")])
    30.0
    """
    x = as_float_array(hrr_pct, "hrr_pct")
    if np.isinf(x).any():
        raise InputError("Expected `hrr_pct` to be finite (NaN where not known).")
    known = x[np.isfinite(x)]
    return float(known.mean()) if known.size else math.nan
