r"""One call from a raw signal to every indicator: :func:`ecg_process` and :func:`eda_process`.

They chain the functions of this package, so that a notebook, the ``wellbeing`` report and a
script get the same numbers:

- :func:`ecg_process`: :func:`~hdtfusion.physio.r_peaks` (with the polarity it chose), the
  baseline-free ECG it took the R peaks on, :func:`~hdtfusion.physio.ecg_quality` per beat, the RR
  intervals, :func:`~hdtfusion.physio.clean_rr`'s NN intervals, the heart rate per beat
  (:math:`60/RR`, at the beat that ends the interval) and per sample (linear between beats, held
  before the second beat and after the last), and the whole record's
  :func:`~hdtfusion.physio.hrv_time`, :func:`~hdtfusion.physio.hrv_frequency` and
  :func:`~hdtfusion.physio.hrv_nonlinear` (None when the record has too few beats for one).
- :func:`eda_process`: :func:`~hdtfusion.physio.eda_components` and
  :func:`~hdtfusion.physio.scr_peaks`, and the SCR rate per minute of the record.

``result.plot()`` draws either (matplotlib, from the ``plots`` extra).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import HdtfusionError, require
from ._checks import are_seconds
from .ecg import detect
from .eda import EdaComponents, ScrPeaks, eda_components, scr_peaks
from .hrv import HrvFrequency, HrvTime, hrv_frequency, hrv_time
from .nonlinear import HrvNonlinear, hrv_nonlinear
from .quality import GOOD, EcgQuality, ecg_quality
from .rr import RrCleaning, breaks_after, clean_rr

__all__ = ["EcgResult", "EdaResult", "ecg_process", "eda_process"]


@dataclass(frozen=True)
class EcgResult:
    """What :func:`ecg_process` found (times in s from the first sample)."""

    sampling_rate_hz: float
    cleaned: np.ndarray  # (N,) the ECG high-passed at 0.5 Hz, the R peaks' signal
    peaks: np.ndarray  # (B,) sample indices
    polarity: str  # "positive" or "negative": the side of the fiducial point
    quality: EcgQuality
    rr_s: np.ndarray  # (B - 1,)
    cleaning: RrCleaning  # clean_rr(rr_s): NN intervals and artefacts
    heart_rate_bpm: np.ndarray  # (B,) per beat, NaN for the first
    heart_rate_per_sample_bpm: np.ndarray  # (N,)
    time: HrvTime | None
    frequency: HrvFrequency | None
    nonlinear: HrvNonlinear | None

    @property
    def nn_s(self) -> np.ndarray:
        """NN intervals (s): the RR intervals after :func:`clean_rr`."""
        return self.cleaning.nn_s

    def plot(self, path: Any = None) -> Any:
        """Return the ECG with its beats coloured by quality (green good, red not) and the heart rate.

        Saved to ``path`` when given. Returns the matplotlib figure.

        Parameters
        ----------
        path : str or os.PathLike, optional
            Where to save the figure.

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        plt = _pyplot()
        t = np.arange(self.cleaned.size) / self.sampling_rate_hz
        fig, (ax, ax2) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True, height_ratios=[2, 1])
        ax.plot(t, self.cleaned, color="#424242", lw=0.6, label="ECG, baseline removed")
        q = self.quality.quality
        scored = np.isfinite(q)  # a beat without a quality (no template yet) is neither good nor poor
        good = scored & (q >= GOOD)
        kinds = (
            (good, "tab:green", f"beat, quality ≥ {GOOD}"),
            (scored & ~good, "tab:red", "beat, poor"),
            (~scored, "tab:gray", "beat, not scored"),
        )
        for sel, colour, label in kinds:
            if sel.any():
                ax.scatter(t[self.peaks[sel]], self.cleaned[self.peaks[sel]], s=14, color=colour, label=label, zorder=3)
        ax.set_ylabel("ECG")
        ax.legend(loc="upper right", fontsize=8)
        share = 100 * self.quality.share_good()
        ax.set_title(f"{len(self.peaks)} beats, {share:.1f} % of the scored good; polarity {self.polarity}")
        ax2.plot(t, self.heart_rate_per_sample_bpm, color="tab:blue", lw=1)
        ax2.set_ylabel("heart rate (bpm)")
        ax2.set_xlabel("time (s)")
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=110)
        return fig


@dataclass(frozen=True)
class EdaResult:
    """What :func:`eda_process` found (times in s from the first sample)."""

    sampling_rate_hz: float
    eda_uS: np.ndarray
    components: EdaComponents
    scr: ScrPeaks
    scr_rate_per_min: float

    @property
    def tonic_uS(self) -> np.ndarray:
        """The tonic level (µS)."""
        return self.components.tonic_uS

    @property
    def phasic_uS(self) -> np.ndarray:
        """The phasic part (µS)."""
        return self.components.phasic_uS

    def plot(self, path: Any = None) -> Any:
        """Plot the conductance with its tonic level and the SCRs marked.

        The conductance with its tonic level and the SCRs marked (onset to peak); saved to ``path`` when given.

        Returns the matplotlib figure.

        Parameters
        ----------
        path : str or os.PathLike, optional
            Where to save the figure.

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        plt = _pyplot()
        t = np.arange(self.eda_uS.size) / self.sampling_rate_hz
        fig, ax = plt.subplots(figsize=(10, 4))
        ax.plot(t, self.eda_uS, color="#424242", lw=0.8, label="skin conductance")
        ax.plot(t, self.tonic_uS, color="tab:blue", lw=1.2, label="tonic level")
        for k, (a, b) in enumerate(zip(self.scr.onset_s, self.scr.peak_s)):
            ax.axvspan(a, b, color="tab:orange", alpha=0.25, lw=0, label="SCR, onset to peak" if k == 0 else None)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("µS")
        ax.set_title(f"{len(self.scr)} SCRs, {self.scr_rate_per_min:.2f} a minute")
        ax.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=110)
        return fig


def ecg_process(ecg: Any, sampling_rate_hz: float, *, polarity: str = "auto") -> EcgResult:
    """Everything this package derives from one ECG (see the module).

    Parameters
    ----------
    ecg : array_like, shape (N,)
        Any unit, at least one second, at least 50 Hz.
    sampling_rate_hz : float
    polarity : {"auto", "positive", "negative"}
        As for :func:`~hdtfusion.physio.r_peaks`.

    Returns
    -------
    EcgResult
    """
    peaks, used, cleaned = detect(ecg, sampling_rate_hz, polarity=polarity)
    fs = float(sampling_rate_hz)
    quality = ecg_quality(cleaned, fs, peaks, baseline_removed=True)
    rr = np.diff(peaks) / fs
    beat = are_seconds(rr)  # a longer stretch without a beat is a gap (no ECG), not an interval
    hr = np.r_[np.nan, np.where(beat, 60.0 / rr, np.nan)] if peaks.size else np.zeros(0)
    per_sample = np.full(cleaned.size, np.nan)
    if beat.any():
        per_sample = np.interp(np.arange(cleaned.size), peaks[1:][beat], 60.0 / rr[beat])
        for a, b in zip(peaks[:-1][~beat].tolist(), peaks[1:][~beat].tolist()):
            per_sample[a + 1 : b] = np.nan
    cleaning = _cleaning(rr, beat)
    series = (cleaning.nn_s, cleaning.breaks)
    return EcgResult(
        fs,
        cleaned,
        peaks,
        used,
        quality,
        rr,
        cleaning,
        hr,
        per_sample,
        _or_none(hrv_time, *series),
        _or_none(hrv_frequency, *series),
        _or_none(hrv_nonlinear, *series),
    )


def _cleaning(rr: np.ndarray, beat: np.ndarray) -> RrCleaning:
    """:func:`clean_rr` of the intervals that are beats, the gaps as breaks, indices into ``rr``."""
    if not beat.any():
        return RrCleaning(np.zeros(0), np.zeros(0, dtype=np.int64), ())
    found = clean_rr(rr[beat], breaks=breaks_after(beat))
    return RrCleaning(found.nn_s, np.flatnonzero(beat)[found.artefacts], found.kinds, found.breaks)


def eda_process(eda_uS: Any, sampling_rate_hz: float, *, amplitude_min_uS: float = 0.01) -> EdaResult:
    """Tonic level, phasic part and SCRs of a skin-conductance signal, and their rate (see the module).

    Parameters
    ----------
    eda_uS : array_like, shape (N,)
        Skin conductance in µS.
    sampling_rate_hz : float
    amplitude_min_uS : float
        As for :func:`~hdtfusion.physio.scr_peaks`.

    Returns
    -------
    EdaResult
        The tonic level, the phasic part, the SCRs and their rate per minute.
    """
    components = eda_components(eda_uS, sampling_rate_hz)
    scr = scr_peaks(eda_uS, sampling_rate_hz, amplitude_min_uS=amplitude_min_uS)
    x = np.asarray(eda_uS, dtype=np.float64)
    minutes = x.size / float(sampling_rate_hz) / 60.0
    return EdaResult(float(sampling_rate_hz), x, components, scr, len(scr) / minutes if minutes > 0 else np.nan)


def _or_none(fn: Any, nn: np.ndarray, breaks: np.ndarray | None) -> Any:
    """``fn(nn, breaks=breaks)``, or None when the series is too short for it."""
    try:
        return fn(nn, breaks=breaks)
    except HdtfusionError:
        return None


def _pyplot() -> Any:
    require("matplotlib", "plots", "the physiology figures")
    import matplotlib.pyplot as plt  # the user's backend: inline in a notebook, a file in a script

    return plt
