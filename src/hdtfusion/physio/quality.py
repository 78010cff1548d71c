r"""ECG signal quality per beat: how much each beat looks like its neighbours.

The measure is the template matching of Orphanidou et al. (2015, "Signal-quality indices for the
electrocardiogram and photoplethysmogram: derivation and applications to wireless monitoring",
IEEE J Biomed Health Inform 19(3):832-838): a beat that noise or a lost electrode has deformed does
not correlate with the average beat.

- Each beat :math:`k` is the segment :math:`b_k` of the baseline-free ECG from
  :data:`BEFORE_S` before its R peak to :data:`AFTER_S` after it (the QRS and most of the T wave).
- Its template :math:`\bar b_k` is the running average beat: the mean of the segments of the
  :data:`TEMPLATE_BEATS` beats centred on it (fewer at the ends of the recording).
- Its quality is the Pearson correlation :math:`q_k = \rho(b_k, \bar b_k)`, clipped to
  :math:`[0, 1]`; a beat whose segment runs off either end of the signal gets NaN.

A beat is **good** when :math:`q_k \ge` :data:`GOOD`, Orphanidou's threshold of 0.66 on the
average correlation of an acceptable 10 s window. Ectopic beats correlate less with a template of
normal beats; in bigeminy the template holds both shapes and both get middling values. The per-beat
value says how clean a beat is, not whether it is normal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import as_array
from ..errors import InputError
from ._checks import rate, signal

__all__ = ["AFTER_S", "BEFORE_S", "GOOD", "TEMPLATE_BEATS", "EcgQuality", "ecg_quality"]

#: The beat's segment starts this long before its R peak (s).
BEFORE_S = 0.25
#: ... and ends this long after it (s).
AFTER_S = 0.40
#: Beats in the running average template.
TEMPLATE_BEATS = 30
#: A beat is good from this correlation on (Orphanidou et al. 2015).
GOOD = 0.66


@dataclass(frozen=True)
class EcgQuality:
    """Per-beat quality of an ECG (see :mod:`hdtfusion.physio.quality`).

    Attributes
    ----------
    peaks : (B,) int, the beats' sample indices
    quality : (B,) float in [0, 1], NaN where the segment runs off the signal
    sampling_rate_hz : float
    """

    peaks: np.ndarray
    quality: np.ndarray
    sampling_rate_hz: float

    @property
    def good(self) -> np.ndarray:
        """Whether each beat is good (quality >= :data:`GOOD`)."""
        return self.quality >= GOOD

    def share_good(self, start_s: float = -np.inf, end_s: float = np.inf) -> float:
        """Return the share of good beats in a time range.

        The share of good beats among the scored beats in ``[start_s, end_s)`` (seconds from the
        first sample); NaN without a scored beat there.

        Parameters
        ----------
        start_s, end_s : float
            The range, seconds from the first sample.

        Returns
        -------
        float
            In [0, 1], or NaN.
        """
        t = self.peaks / self.sampling_rate_hz
        sel = (t >= start_s) & (t < end_s) & np.isfinite(self.quality)
        return float(self.good[sel].mean()) if sel.any() else float("nan")

    def windows(self, window_s: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
        """Return the share of good beats per consecutive window: ``(window starts (s), shares)``.

        Parameters
        ----------
        window_s : float
            The windows' length, seconds.

        Returns
        -------
        starts : ndarray
            Each window's start, seconds.
        shares : ndarray
            Its share of good beats (NaN without a scored beat).
        """
        if not window_s > 0:
            raise InputError(f"Expected `window_s` > 0, got {window_s!r}.")
        end = self.peaks[-1] / self.sampling_rate_hz if len(self.peaks) else 0.0
        starts = np.arange(0.0, end + 1e-9, window_s)
        return starts, np.array([self.share_good(a, a + window_s) for a in starts])


def ecg_quality(ecg: Any, sampling_rate_hz: float, peaks: Any, *, baseline_removed: bool = False) -> EcgQuality:
    """Quality of each beat of an ECG (see the module).

    Parameters
    ----------
    ecg : array_like, shape (N,)
        The ECG, any unit.
    sampling_rate_hz : float
    peaks : array_like of int, shape (B,)
        Its R peaks (:func:`hdtfusion.physio.r_peaks`), increasing.
    baseline_removed : bool
        Whether ``ecg`` is already high-passed (else it is, at 0.5 Hz).

    Returns
    -------
    EcgQuality
    """
    fs = rate(sampling_rate_hz, low=50.0)
    x = signal(ecg, "ecg", min_len=1)
    p = as_array(peaks, "peaks")
    if p.ndim != 1 or (p.size and (not np.issubdtype(p.dtype, np.integer) or p.min() < 0 or p.max() >= x.size)):
        raise InputError(f"Expected `peaks` as increasing sample indices into the {x.size} samples.")
    if p.size > 1 and (np.diff(p) <= 0).any():
        raise InputError("Expected `peaks` to be increasing.")
    if not baseline_removed:
        from scipy import signal as sps

        if x.size > 15:
            x = sps.sosfiltfilt(sps.butter(2, 0.5, btype="high", fs=fs, output="sos"), x)
    a, b = round(BEFORE_S * fs), round(AFTER_S * fs)
    inside = (p - a >= 0) & (p + b < x.size)
    q = np.full(p.size, np.nan)
    k = np.flatnonzero(inside)
    if k.size >= 2:
        S = x[p[k, None] + np.arange(-a, b + 1)]
        S = S - S.mean(axis=1, keepdims=True)
        c = np.vstack([np.zeros(S.shape[1]), np.cumsum(S, axis=0)])
        half = TEMPLATE_BEATS // 2
        lo = np.clip(np.arange(k.size) - half, 0, None)
        hi = np.clip(np.arange(k.size) + half + 1, None, k.size)
        T = (c[hi] - c[lo]) / (hi - lo)[:, None]
        T = T - T.mean(axis=1, keepdims=True)
        num = (S * T).sum(axis=1)
        den = np.sqrt((S * S).sum(axis=1) * (T * T).sum(axis=1))
        with np.errstate(invalid="ignore", divide="ignore"):
            q[k] = np.clip(np.where(den > 0, num / den, 0.0), 0.0, 1.0)
    return EcgQuality(p.astype(np.int64), q, fs)
