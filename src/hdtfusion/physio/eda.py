r"""Electrodermal activity: tonic and phasic components, skin-conductance responses (SCRs).

Both functions first make the signal robust and smooth, on an analysis grid of about
:data:`ANALYSIS_HZ`:

1. **Glitches out.** A running median over ``3 * (fs // 20)`` samples (3 for ``fs < 60`` Hz): a
   single-sample (and any shorter than a third of the window) glitch cannot move the result.
2. **Smoothing.** A zero-phase Butterworth low-pass (order 2) at :data:`SMOOTH_HZ`, then every
   ``fs // 20``-th sample, gives :math:`s(t)`; an SCR rises over 1-3 s, so its shape survives.
   Both steps are shift-equivariant (no blocks): an excerpt that starts at any sample sees the
   same signal, up to the filter's edge transients of a few seconds.

**Tonic level** :math:`s_T`: the morphological opening of :math:`s` (the running minimum, then the
running maximum, both over :data:`TONIC_WINDOW_S`), averaged over the same window, and never above
the opening: a lower envelope, so the tonic never lies above :math:`s` at :math:`s`'s own samples
(on a convex decay the average alone would). Between them it is interpolated to the input's
samples, where it can lie above the input (by the input's noise) and a little above the input
low-passed at :data:`SMOOTH_HZ` (where :math:`s` bends between its samples): on the two real
PLUX recordings, above the input at 6.2 % and 14.9 % of the samples, above the low-passed input
at 7.6 % and 18.4 %, by at most 0.020 µS. Conductance responses only add to the level, so the
opening removes every response shorter than the window and follows a linear drift exactly. The **phasic** part is the
input minus the tonic level (interpolated back to the input's samples), so ``tonic + phasic`` is
the input.

**SCRs** are found on the driver :math:`d = s + \tau\,ds/dt` (:math:`\tau` =
:data:`DRIVER_TAU_S`), which partly undoes each response's slow decay, so that one riding on the
tail of another still stands out:

- a rise of :math:`d` by ``amplitude_min_uS`` followed by a fall of as much (hysteresis on its
  turning points) marks a response; ``onset_s`` is the trough of :math:`s` while :math:`d` rises
  (the lowest point the response starts from);
- ``peak_s`` is the first maximum of :math:`s` after the onset, within :data:`MAX_RISE_S` (a rise
  that does not stop within it is a drift, not a response);
- ``amplitude_uS`` :math:`= s(t_{peak}) - s(t_{onset})`, the trough-to-peak rise (the definition
  of neurokit2 and of most toolboxes). It uses neither the tonic level nor any signal outside the
  response, so a response is measured the same in a whole recording and in any excerpt that holds
  it and 10 s before it (the filter's settling). A response riding on the steep decay of another
  is measured smaller than its own size, the price of that independence;
- ``rise_time_s`` :math:`= t_{peak} - t_{onset}`;
- ``recovery_time_s`` the time from the peak until :math:`s` is back down by half the amplitude
  (NaN if the next response or the end of the signal comes first);
- ``prominence_uS`` the prominence in :math:`s` of the response's highest point up to a second
  after ``peak_s`` (its height above the higher of its two bases; 0 where that point is not a
  local maximum, on a rising drift), a context-light measure to filter responses by.

**The default minimum amplitude** is 0.01 µS, the smallest of the criteria common in the
literature (0.01-0.05 µS; Boucsein et al. 2012, the Society for Psychophysiological Research's
recommendations for electrodermal measurement). It is the most sensitive, above the
biosignalsplux's resolution and the smoothing's residual noise, so that no response a study might
count is lost at detection; a study that counts only clear responses sets 0.05 µS, or filters by
``amplitude_uS`` or ``prominence_uS``. Responses near the threshold depend on the signal around
them (docs/physiology.md).

A response still rising at the end of the signal is not reported. Times are seconds from the
first sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from ._checks import rate, signal

__all__ = [
    "ANALYSIS_HZ",
    "DRIVER_TAU_S",
    "MAX_RISE_S",
    "SMOOTH_HZ",
    "TONIC_WINDOW_S",
    "EdaComponents",
    "ScrPeaks",
    "eda_components",
    "scr_peaks",
]

#: Rate of the analysis grid (Hz): inputs at 60 Hz and more are reduced to it (a running median, then every
#: ``fs // 20``-th sample).
ANALYSIS_HZ = 20.0
#: Low-pass corner of the smoothed conductance (Hz).
SMOOTH_HZ = 1.0
#: Window of the tonic level's opening and averaging (s).
TONIC_WINDOW_S = 20.0
#: Decay time constant undone in the SCR driver :math:`s + \tau\,ds/dt` (s).
DRIVER_TAU_S = 2.0
#: Longest rise from onset to peak (s).
MAX_RISE_S = 6.0


@dataclass(frozen=True)
class EdaComponents:
    """Tonic level and phasic part of a conductance signal (µS, same samples as the input)."""

    tonic_uS: np.ndarray
    phasic_uS: np.ndarray


@dataclass(frozen=True)
class ScrPeaks:
    """Skin-conductance responses, one entry per response (times in s from the first sample)."""

    onset_s: np.ndarray
    peak_s: np.ndarray
    amplitude_uS: np.ndarray
    rise_time_s: np.ndarray
    recovery_time_s: np.ndarray
    #: Each response's prominence in the smoothed signal (µS): the height of its top above the
    #: higher of the two lowest points between it and a higher peak on either side
    #: (``scipy.signal.peak_prominences``). A user who wants only clear responses keeps those of
    #: 0.05 µS or more.
    prominence_uS: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        """Return the number of responses."""
        return len(self.onset_s)

    def __repr__(self) -> str:
        """List the responses' onsets and amplitudes."""
        if not len(self):
            return "ScrPeaks(none)"
        return f"ScrPeaks({len(self)} responses, median amplitude {np.median(self.amplitude_uS):.3f} µS)"


def analysis_grid(eda_uS: Any, sampling_rate_hz: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Return the signal on the analysis grid, robustly smoothed.

    ``(x, s, fa, t)``: the input, the robust smoothed signal on the analysis grid, its rate,
    and the grid's times (s from the first input sample).
    """
    fs = rate(sampling_rate_hz, low=1.0)
    x = signal(eda_uS, "eda_uS", min_len=3)
    block = int(fs // ANALYSIS_HZ) if fs >= 3 * ANALYSIS_HZ else 1
    n = len(x) // block
    if n < 3:
        block, n = 1, len(x)
    fa = fs / block
    from scipy.ndimage import median_filter
    from scipy.signal import sosfiltfilt  # here, not at import: scipy.signal takes 0.6 s to load

    # a running median (not block medians): shift-equivariant, so an excerpt sees the same signal
    robust = median_filter(x, size=block * 3 if block > 1 else 3, mode="nearest")
    if fs > 2.5 * SMOOTH_HZ and len(x) > 12 * block:
        smooth = sosfiltfilt(_lowpass(fs), robust)
    else:
        smooth = robust
    idx = np.arange(n) * block + block // 2
    t = idx / fs
    return x, smooth[idx], fa, t


@lru_cache(maxsize=16)
def _lowpass(fa: float) -> np.ndarray:
    from scipy.signal import butter

    return butter(2, SMOOTH_HZ, fs=fa, output="sos")


def tonic_level(s: np.ndarray, fa: float) -> np.ndarray:
    """Return the tonic level of the smoothed signal ``s`` (rate ``fa``): a lower envelope.

    The morphological opening over :data:`TONIC_WINDOW_S`, averaged over the same window, and
    never above the opening itself, so never above ``s`` at its samples (on a convex decay the
    average of the opening would lie above it). What holds at the input's samples, after the
    interpolation, is in the module's description.
    """
    from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d

    w = max(1, round(TONIC_WINDOW_S * fa)) | 1  # odd: a centred window, so the opening is <= s
    opened = maximum_filter1d(minimum_filter1d(s, w, mode="nearest"), w, mode="nearest")
    return np.minimum(uniform_filter1d(opened, w, mode="nearest"), opened)


def eda_components(eda_uS: Any, sampling_rate_hz: float) -> EdaComponents:
    """Split skin conductance into its tonic level and phasic part.

    Parameters
    ----------
    eda_uS : array_like, shape (N,)
        Skin conductance in µS (e.g. from :func:`hdtfusion.adapters.plux.read_opensignals`);
        finite, at least 3 samples.
    sampling_rate_hz : float
        Its rate, at least 1 Hz.

    Returns
    -------
    EdaComponents
        ``tonic_uS`` (the method is in the module docstring) and ``phasic_uS = eda - tonic``,
        both of length ``N``.

    Raises
    ------
    InputError
        If the signal is not finite and 1-D, or the rate is below 1 Hz.
    """
    x, s, fa, t = analysis_grid(eda_uS, sampling_rate_hz)
    tonic_grid = tonic_level(s, fa)
    fs = float(sampling_rate_hz)
    tonic = np.interp(np.arange(len(x)) / fs, t, tonic_grid)
    return EdaComponents(tonic_uS=tonic, phasic_uS=x - tonic)


def scr_peaks(eda_uS: Any, sampling_rate_hz: float, *, amplitude_min_uS: float = 0.01) -> ScrPeaks:
    """Skin-conductance responses in a conductance signal.

    Parameters
    ----------
    eda_uS : array_like, shape (N,)
        Skin conductance in µS; finite, at least 3 samples.
    sampling_rate_hz : float
        Its rate, at least 1 Hz.
    amplitude_min_uS : float
        Smallest trough-to-peak rise that counts, and the fall that ends a response (µS).

    Returns
    -------
    ScrPeaks
        One entry per response; the definitions are in the module docstring. Single-sample
        glitches never become responses.

    Raises
    ------
    InputError
        If the signal is not finite and 1-D, the rate is below 1 Hz or ``amplitude_min_uS <= 0``.
    """
    amin = rate(amplitude_min_uS, "amplitude_min_uS")
    _, s, fa, t = analysis_grid(eda_uS, sampling_rate_hz)
    return responses(s, fa, t, amin)


def responses(s: np.ndarray, fa: float, t: np.ndarray, amin: float) -> ScrPeaks:
    """Return the responses in the smoothed signal ``s`` (rate ``fa``, times ``t``; see the module).

    Each depends only on the signal from its driver's rise to its peak, and a response's recovery
    on the signal up to the next onset: an excerpt that holds a response and 10 s before it finds
    it as the whole recording does.
    """
    drive = s + DRIVER_TAU_S * np.gradient(s) * fa
    starts, tops = _rises(drive, amin)
    onsets: list[int] = []
    peaks: list[int] = []
    amps: list[float] = []
    reach = max(2, round(MAX_RISE_S * fa))
    for i, (o, top) in enumerate(zip(starts, tops)):
        # the onset: the signal's lowest point while the driver rises (the trough the response starts from)
        o = o + int(np.argmin(s[o : top + 1]))
        end = min(starts[i + 1] if i + 1 < len(starts) else len(s), o + reach)
        falls = np.flatnonzero(np.diff(s[o:end]) < 0)
        if not len(falls):
            continue  # still rising at the end of the reach: a drift, not a response
        p = o + int(falls[0])
        rise = float(s[p] - s[o])
        if p > o and rise >= amin:
            onsets.append(int(o))
            peaks.append(p)
            amps.append(rise)
    on, pk = np.array(onsets, dtype=np.int64), np.array(peaks, dtype=np.int64)
    amp = np.array(amps)
    recovery = np.full(len(pk), np.nan)
    for i, (p, a) in enumerate(zip(pk, amp)):
        end = on[i + 1] if i + 1 < len(on) else len(s)
        below = np.flatnonzero(s[p:end] <= s[p] - 0.5 * a)
        if len(below):
            recovery[i] = t[p + below[0]] - t[p]
    return ScrPeaks(
        onset_s=t[on],
        peak_s=t[pk],
        amplitude_uS=amp,
        rise_time_s=t[pk] - t[on],
        recovery_time_s=recovery,
        prominence_uS=_prominences(s, on, pk, fa),
    )


def _prominences(s: np.ndarray, on: np.ndarray, pk: np.ndarray, fa: float) -> np.ndarray:
    """Return each response's prominence.

    The prominence in ``s`` of each response's highest point from its onset to a second after its
    peak (0 where that point is not a local maximum: a response on a rising drift).
    """
    import warnings

    from scipy.signal import peak_prominences

    if not pk.size:
        return np.zeros(0)
    reach = max(1, round(fa))
    top = np.array([o + int(np.argmax(s[o : min(s.size, p + reach + 1)])) for o, p in zip(on.tolist(), pk.tolist())])
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="some peaks have a prominence of 0")
        return peak_prominences(s, top)[0]


def _rises(s: np.ndarray, amin: float) -> tuple[np.ndarray, np.ndarray]:
    """Onset and peak indices: hysteresis of ``amin`` on the alternating extrema of ``s``."""
    d = np.sign(np.diff(s))
    nz = np.flatnonzero(d)
    if len(nz) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # turning points: where the (non-zero) slope changes sign, plus both ends
    ds = d[nz]
    turns = nz[1:][ds[1:] != ds[:-1]]
    ext = np.unique(np.concatenate(([0], turns, [len(s) - 1])))
    onsets: list[int] = []
    peaks: list[int] = []
    low = int(ext[0])
    high = -1
    for i in ext[1:]:
        v = s[i]
        if high < 0:
            if v < s[low]:
                low = int(i)
            elif v >= s[low] + amin:
                high = int(i)
        elif v > s[high]:
            high = int(i)
        elif v <= s[high] - amin:
            onsets.append(low)
            peaks.append(high)
            low, high = int(i), -1
    return np.array(onsets, dtype=np.int64), np.array(peaks, dtype=np.int64)
