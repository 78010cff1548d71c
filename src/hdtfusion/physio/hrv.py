r"""Heart-rate variability of a series of normal-to-normal (NN) intervals.

**Time domain** (:func:`hrv_time`), with :math:`NN_i` in ms, :math:`i = 1..n`, and
:math:`\Delta_i = NN_{i+1} - NN_i`:

- ``mean_nn_ms`` :math:`= \overline{NN}`; ``mean_hr_bpm`` :math:`= 60000/\overline{NN}`;
- ``sdnn_ms`` = the standard deviation of :math:`NN` (ddof = 1);
- ``rmssd_ms`` :math:`= \sqrt{\frac{1}{n-1}\sum \Delta_i^2}`; ``sdsd_ms`` = the standard deviation
  of :math:`\Delta` (ddof = 1);
- ``pnn50`` / ``pnn20`` :math:`= 100\,\#\{|\Delta_i| > 50\text{ (20) ms}\}/n` — divided by the number
  of intervals, as neurokit2 does (some tools divide by :math:`n-1`).

With ``breaks`` (a gap before an interval), :math:`\Delta_i` is taken only between contiguous
intervals: a difference across a gap is not a beat-to-beat change, and the pNN denominators are
the number of differences plus one (neurokit2's, which is :math:`n` without a gap).

**Frequency domain** (:func:`hrv_frequency`): the NN series, placed at its beat times, is resampled
evenly at :data:`RESAMPLE_HZ` (cubic spline), linearly detrended and its power spectral density
:math:`S(f)` in ms²/Hz estimated by Welch's method (``scipy.signal.welch``: periodic Hann segments
of up to :data:`WELCH_SEGMENT_S`, half overlap, each linearly detrended) or, with
``method="lombscargle"``, by the Lomb-Scargle periodogram :math:`P(f)` of the
uneven series, :math:`S = 2P\,T/n` (:math:`T` its duration). Band powers are
:math:`P_b = \int_b S(f)\,df` in **ms², never normalised**: VLF :data:`VLF_HZ`, LF :data:`LF_HZ`,
HF :data:`HF_HZ`; ``lf_hf`` :math:`= P_{LF}/P_{HF}`, ``lf_nu`` :math:`= 100\,P_{LF}/(P_{LF}+P_{HF})`,
``hf_nu`` likewise. A band whose lowest frequency does not fit twice into the series (VLF needs
10 minutes) is NaN rather than a number that means nothing.

With ``breaks``, no spectrum spans a gap: Welch's segments are taken within the runs of contiguous
intervals (a run shorter than a segment gives none) and averaged over all runs; the Lomb-Scargle
periodograms of the runs are averaged, weighted by their durations. The resolution, and so which
bands are defined, is that of the longest run. ``breaks`` are for gaps (signal lost, intervals
left out); an isolated artefact is corrected by :func:`~hdtfusion.physio.clean_rr`, which keeps
the series contiguous.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ._checks import AsDict, intervals

__all__ = [
    "HF_HZ",
    "LF_HZ",
    "LOMBSCARGLE_MAX",
    "RESAMPLE_HZ",
    "VLF_HZ",
    "WELCH_SEGMENT_S",
    "HrvFrequency",
    "HrvTime",
    "hrv_frequency",
    "hrv_time",
]

VLF_HZ = (0.0033, 0.04)
LF_HZ = (0.04, 0.15)
HF_HZ = (0.15, 0.4)
#: Rate of the evenly resampled NN series (Hz).
RESAMPLE_HZ = 4.0
#: The most NN intervals Lomb-Scargle takes (about 25 minutes of beats): its cost is O(n²).
LOMBSCARGLE_MAX = 2_000
#: Longest Welch segment (s); shorter series use one segment of their whole length.
WELCH_SEGMENT_S = 256.0


@dataclass(frozen=True)
class HrvTime(AsDict):
    """Time-domain HRV of ``n`` NN intervals (definitions in :mod:`hdtfusion.physio.hrv`)."""

    mean_nn_ms: float
    sdnn_ms: float
    rmssd_ms: float
    sdsd_ms: float
    pnn50: float
    pnn20: float
    mean_hr_bpm: float
    n: int


@dataclass(frozen=True)
class HrvFrequency(AsDict):
    """Frequency-domain HRV: absolute band powers (ms²) and their ratios."""

    vlf_ms2: float
    lf_ms2: float
    hf_ms2: float
    lf_hf: float
    lf_nu: float
    hf_nu: float


def hrv_time(nn_s: Any, *, breaks: Any = None) -> HrvTime:
    """Time-domain HRV of NN intervals.

    Parameters
    ----------
    nn_s : array_like, shape (n,), or RrCleaning
        NN intervals in seconds (each in [0.0001, 5) s), artefacts already corrected (see
        :func:`hdtfusion.physio.clean_rr`, whose result can be passed as it is); at least 2.
    breaks : array_like of bool, shape (n,), optional
        True where an interval does not follow the one before it (a gap in the recording,
        intervals left out rather than corrected): the successive differences (RMSSD, SDSD,
        pNN50, pNN20) are taken only within runs of contiguous intervals, never across a gap.

    Returns
    -------
    HrvTime
        The measures defined in the module docstring; equal to neurokit2's ``hrv_time`` on the
        same series (tests/test_physio.py).

    Raises
    ------
    InputError
        Fewer than 2 intervals, or values that are not seconds.
    """
    from .nonlinear import successive_pairs
    from .rr import RrCleaning

    if isinstance(nn_s, RrCleaning):
        nn_s = nn_s.nn_s
    nn = 1000.0 * intervals(nn_s, "nn_s")
    if len(nn) < 2:
        raise InputError(f"hrv_time needs at least 2 NN intervals, got {len(nn)}.")
    a, b = successive_pairs(nn, breaks)
    d = b - a
    mean = float(nn.mean())
    return HrvTime(
        mean_nn_ms=mean,
        sdnn_ms=float(nn.std(ddof=1)),
        rmssd_ms=float(np.sqrt(np.mean(d * d))) if len(d) else float("nan"),
        sdsd_ms=float(d.std(ddof=1)) if len(d) > 1 else float("nan"),
        pnn50=float(100.0 * np.count_nonzero(np.abs(d) > 50.0) / (len(d) + 1)),
        pnn20=float(100.0 * np.count_nonzero(np.abs(d) > 20.0) / (len(d) + 1)),
        mean_hr_bpm=60000.0 / mean,
        n=len(nn),
    )


def hrv_frequency(nn_s: Any, *, method: str = "welch", breaks: Any = None) -> HrvFrequency:
    """Frequency-domain HRV of NN intervals.

    Parameters
    ----------
    nn_s : array_like, shape (n,), or RrCleaning
        NN intervals in seconds, artefacts corrected; at least 4 and 5 s in total (in the longest
        run of contiguous intervals, with ``breaks``).
    method : {"welch", "lombscargle"}
        Welch on the series resampled at 4 Hz (default), or Lomb-Scargle on the uneven series (at
        most :data:`LOMBSCARGLE_MAX` intervals).
    breaks : array_like of bool, shape (n,), optional
        True where an interval does not follow the one before it (a gap, intervals left out). The
        series is then cut into its runs of contiguous intervals, and no spectrum spans a gap:
        Welch's segments are taken within runs (those shorter than a segment left out) and
        averaged over all of them; Lomb-Scargle's periodograms of the runs are averaged, weighted
        by their durations. Without it, a gap joins the intervals on either side as if they were
        contiguous, which moves power between the bands.

    Returns
    -------
    HrvFrequency
        Band powers in ms² (NaN for a band the series, or its longest run, is too short to
        resolve) and ratios.

    Raises
    ------
    InputError
        Too short a series, values that are not seconds, ``breaks`` of the wrong shape, or an
        unknown ``method``.
    """
    from .nonlinear import check_breaks
    from .rr import RrCleaning

    if method not in ("welch", "lombscargle"):
        raise InputError(f"Unknown `method` {method!r}; expected 'welch' or 'lombscargle'.")
    if isinstance(nn_s, RrCleaning):
        nn_s = nn_s.nn_s
    nn = 1000.0 * intervals(nn_s, "nn_s")
    runs = _runs(nn, check_breaks(nn, breaks))
    times = [np.cumsum(r) / 1000.0 for r in runs]
    longest = int(np.argmax([t[-1] - t[0] for t in times]))
    duration = times[longest][-1] - times[longest][0]
    if len(runs[longest]) < 4 or duration < 5.0:
        raise InputError(
            f"hrv_frequency needs at least 4 NN intervals spanning 5 s, got {len(runs[longest])} over "
            f"{duration:.1f} s" + (" in its longest run" if len(runs) > 1 else "") + "."
        )
    if method == "lombscargle" and len(nn) > LOMBSCARGLE_MAX:
        raise InputError(
            f"Lomb-Scargle takes at most {LOMBSCARGLE_MAX:,} NN intervals (its cost grows with the square of "
            f"their number), got {len(nn):,}: use method='welch', or windows"
        )
    if method == "welch":
        freqs, psd = _welch_runs(times, runs, longest)
    else:
        freqs, psd = _lombscargle_runs(times, runs, duration)
    df = freqs[1] - freqs[0]

    def band(lo_hi: tuple[float, float]) -> float:
        lo, hi = lo_hi
        if duration < 2.0 / lo:
            return float("nan")
        return float(psd[(freqs >= lo) & (freqs < hi)].sum() * df)

    vlf, lf, hf = band(VLF_HZ), band(LF_HZ), band(HF_HZ)
    total = lf + hf
    return HrvFrequency(
        vlf_ms2=vlf,
        lf_ms2=lf,
        hf_ms2=hf,
        lf_hf=lf / hf if hf > 0 else float("nan"),
        lf_nu=100.0 * lf / total if total > 0 else float("nan"),
        hf_nu=100.0 * hf / total if total > 0 else float("nan"),
    )


def _runs(nn: np.ndarray, breaks: np.ndarray | None) -> list[np.ndarray]:
    """Return the runs of contiguous intervals (the whole series without ``breaks``).

    Runs of one interval, which have no spectrum, are left out unless there is nothing else.
    """
    if breaks is None:
        return [nn]
    starts = np.flatnonzero(breaks)
    cuts = np.unique(np.concatenate(([0], starts, [len(nn)])))
    runs = [nn[a:b] for a, b in itertools.pairwise(cuts.tolist()) if b > a]
    return [r for r in runs if len(r) > 1] or runs


def _welch_runs(times: list[np.ndarray], runs: list[np.ndarray], longest: int) -> tuple[np.ndarray, np.ndarray]:
    """Return Welch's PSD over the runs: the segments of every run long enough, averaged alike.

    The segment length is that of one run alone (:func:`_welch`), capped by the longest run.
    """
    if len(runs) == 1:
        return _welch(times[0], runs[0])
    nperseg = min(len(_grid(times[longest])), int(WELCH_SEGMENT_S * RESAMPLE_HZ))
    f, total, count = None, 0.0, 0
    for t, nn in zip(times, runs):
        n = len(_grid(t))
        if n < nperseg:
            continue  # shorter than a segment: no segment fits in it (the longest run always has one)
        segments = 1 + (n - nperseg) // (nperseg // 2)
        f, p = _welch(t, nn, nperseg)
        total = total + segments * p
        count += segments
    assert f is not None  # (the longest run has a segment)
    return f, np.asarray(total) / count


def _lombscargle_runs(
    times: list[np.ndarray], runs: list[np.ndarray], duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return the runs' Lomb-Scargle PSDs on the longest run's grid, averaged by duration."""
    total = None
    weight = 0.0
    for t, nn in zip(times, runs):
        if len(nn) < 4:
            continue
        f, p = _lombscargle(t, nn, duration)
        w = t[-1] - t[0]
        total = w * p if total is None else total + w * p
        weight += w
    assert total is not None  # (the longest run has at least 4 intervals)
    return f, total / weight


def _grid(t: np.ndarray) -> np.ndarray:
    return np.arange(t[0], t[-1], 1.0 / RESAMPLE_HZ)


def _welch(t: np.ndarray, nn: np.ndarray, nperseg: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return the NN series on an even grid and its PSD by ``scipy.signal.welch``.

    Periodic Hann segments of ``min(n, WELCH_SEGMENT_S * RESAMPLE_HZ)`` samples (or ``nperseg``)
    with half overlap, each linearly detrended, zero-padded to at least 1/128 Hz resolution,
    one-sided density in ms²/Hz, averaged by the mean.
    """
    from scipy import signal as sps  # here, not at import: scipy.signal takes 0.6 s to load
    from scipy.interpolate import make_interp_spline

    grid = _grid(t)
    even = make_interp_spline(t, nn, k=3)(grid)  # the not-a-knot cubic spline
    if nperseg is None:
        nperseg = min(len(grid), int(WELCH_SEGMENT_S * RESAMPLE_HZ))
    # zero-padding to at least 1/128 Hz keeps the band edges from falling between coarse bins
    nfft = max(nperseg, int(2 ** np.ceil(np.log2(128 * RESAMPLE_HZ))))
    return sps.welch(
        even, RESAMPLE_HZ, window="hann", nperseg=nperseg, noverlap=nperseg // 2, nfft=nfft, detrend="linear"
    )


def _lombscargle(t: np.ndarray, nn: np.ndarray, grid_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return the Lomb-Scargle PSD (ms²/Hz) of the uneven series, on a grid of ``1 / (8 grid_s)`` Hz.

    ``grid_s`` is the duration whose resolution the grid refines (the series' own by default).
    """
    from scipy import signal as sps  # here, not at import: scipy.signal takes 0.6 s to load

    y = sps.detrend(nn, type="linear")
    duration = t[-1] - t[0]
    # a grid 8 times finer than the 1/T resolution, so that sums over bins integrate each peak
    df = 1.0 / (8.0 * (duration if grid_s is None else grid_s))
    freqs = np.arange(1, int(HF_HZ[1] / df) + 2) * df
    # in blocks of frequencies: the same values, with memory of one block at a time
    w = 2 * np.pi * freqs
    # (a block of one frequency comes back 0-d from scipy: atleast_1d)
    power = np.concatenate([np.atleast_1d(sps.lombscargle(t, y, w[k : k + 256])) for k in range(0, len(w), 256)])
    # P(f) ~ |sum y e^{-2 pi i f t}|^2 / N, so the one-sided PSD is 2 P / f_s with f_s = N / T
    return freqs, 2.0 * power * duration / len(t)
