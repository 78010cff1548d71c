r"""R peaks in a single-lead ECG.

The detector is tuned for the Polar H10's 130 Hz µV stream, and works at any rate of 50 Hz and more:

1. **QRS energy.** The ECG is band-passed to :data:`QRS_BAND_HZ` (Butterworth, order 3, zero
   phase), differentiated, squared, and averaged over :data:`INTEGRATION_S`:
   :math:`e[n] = \frac{1}{W}\sum_{|k|<W/2} \big(\dot{x}_{bp}[n+k]\big)^2`.
2. **Adaptive threshold.** A sample belongs to a QRS complex where :math:`e[n]` exceeds
   :data:`THRESHOLD` times the largest :math:`e` within :data:`REFERENCE_S` around it; runs shorter
   than :data:`MIN_QRS_S` are dropped.
3. **Fiducial point.** The R peak of a run is its largest sample of the ECG high-passed at
   :data:`BASELINE_HZ` (the positive R wave; for an inverted lead pass ``-ecg``).
4. **Refractory period.** Of runs whose peaks are closer than :data:`REFRACTORY_S` (a rate of
   200 bpm), the one with the most QRS energy wins: muscle noise near a beat cannot split it.

On the real 10-minute Polar H10 recording full of premature ventricular beats in the validation
data, the intervals between these peaks reproduce 99.2 % of the strap's own RR values within 12 ms
(docs/validation.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._checks import rate, signal

__all__ = [
    "BASELINE_HZ",
    "INTEGRATION_S",
    "MIN_QRS_S",
    "QRS_BAND_HZ",
    "REFERENCE_S",
    "REFRACTORY_S",
    "THRESHOLD",
    "r_peaks",
]

#: Pass band of the QRS energy (Hz); the upper edge is lowered to 0.4 fs for slow streams.
QRS_BAND_HZ = (5.0, 25.0)
#: Length of the moving average of the squared derivative (s).
INTEGRATION_S = 0.1
#: Fraction of the local maximum energy that starts a QRS run.
THRESHOLD = 0.15
#: Window of the local maximum energy (s).
REFERENCE_S = 4.0
#: Shortest run that counts as a QRS complex (s).
MIN_QRS_S = 0.03
#: Two R peaks are at least this far apart (s).
REFRACTORY_S = 0.3
#: High-pass corner removing baseline wander before the fiducial point is taken (Hz).
BASELINE_HZ = 0.5


def r_peaks(ecg: Any, sampling_rate_hz: float) -> np.ndarray:
    """Sample indices of the R peaks in a single-lead ECG.

    Parameters
    ----------
    ecg : array_like, shape (N,)
        The ECG, any unit (the Polar H10 sends µV); finite, at least one second long.
    sampling_rate_hz : float
        Its sampling rate, at least 50 Hz (the H10's nominal 130 Hz is fine; its true rate of
        about 130.16 Hz changes nothing here).

    Returns
    -------
    numpy.ndarray of int64, shape (B,)
        Increasing indices into ``ecg``, one per detected beat.

    Raises
    ------
    InputError
        If ``ecg`` is not a finite 1-D array of at least one second, or the rate is below 50 Hz.

    Notes
    -----
    The steps and their constants are in the module docstring. Cost is linear in ``N``:
    about 10 ms for ten minutes at 130 Hz (9-12 ms measured).
    """
    from scipy import signal as sps  # here, not at import: scipy.signal takes 0.6 s to load
    from scipy.ndimage import maximum_filter1d

    fs = rate(sampling_rate_hz, low=50.0)
    x = signal(ecg, "ecg", min_len=int(np.ceil(fs)))
    low, high = QRS_BAND_HZ[0], min(QRS_BAND_HZ[1], 0.4 * fs)
    band = sps.sosfiltfilt(sps.butter(3, [low, high], btype="band", fs=fs, output="sos"), x)
    width = max(1, round(INTEGRATION_S * fs))
    energy = np.convolve(np.gradient(band) ** 2, np.ones(width) / width, mode="same")
    reference = maximum_filter1d(energy, size=max(1, round(REFERENCE_S * fs)))
    above = np.concatenate(([0], (energy > THRESHOLD * reference).astype(np.int8), [0]))
    edges = np.diff(above)
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    keep = (ends - starts) >= max(1, round(MIN_QRS_S * fs))
    starts, ends = starts[keep], ends[keep]
    if len(starts) == 0:
        return np.zeros(0, dtype=np.int64)
    hp = sps.sosfiltfilt(sps.butter(2, BASELINE_HZ, btype="high", fs=fs, output="sos"), x)
    peaks = np.array([s + int(np.argmax(hp[s:e])) for s, e in zip(starts, ends)], dtype=np.int64)
    strength = np.maximum.reduceat(energy, starts)
    return _refractory(peaks, strength, round(REFRACTORY_S * fs))


def _refractory(peaks: np.ndarray, strength: np.ndarray, gap: int) -> np.ndarray:
    """Keep, strongest first, the peaks with no kept peak closer than ``gap`` samples."""
    if len(peaks) < 2 or np.diff(peaks).min() >= gap:
        return peaks
    kept = np.zeros(len(peaks), dtype=bool)
    for k in np.argsort(-strength, kind="stable"):
        lo = np.searchsorted(peaks, peaks[k] - gap + 1)
        hi = np.searchsorted(peaks, peaks[k] + gap)
        if not kept[lo:hi].any():
            kept[k] = True
    return peaks[kept]
