r"""The physiological indicators of a simulated session against its truth (``hdtfusion demo``).

- **R peaks**: :func:`~hdtfusion.physio.r_peaks` on the simulated 130 Hz ECG, matched one to one
  with the true beats within 50 ms (:func:`match_events`): F1 and the median timing error.
- **HRV**: the strap's RR notifications fed to :class:`~hdtfusion.physio.HrvWindow` (60 s, every
  5 s) as a live session does; each window's RMSSD against the RMSSD of the true sinus intervals
  ending in the same window: :math:`e = 100\,(\mathrm{RMSSD}/\mathrm{RMSSD}^\star - 1)` %.
- **EDA**: :func:`~hdtfusion.physio.scr_peaks` on the whole conductance signal, onsets matched with
  the true ones within 1 s; :class:`~hdtfusion.physio.EdaWindow` for the SCR rate and tonic level.
- **Stress against rest**: the medians of heart rate, RMSSD and SCR rate over the windows that lie
  entirely inside a stress episode and over those that touch none.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import as_float_array, check_positive, check_shape
from .ecg import r_peaks
from .eda import scr_peaks
from .hrv import hrv_time
from .windows import EdaWindow, HrvWindow

__all__ = ["evaluate_physiology", "match_events"]


def match_events(detected: Any, truth: Any, tolerance: float) -> tuple[float, np.ndarray]:
    """One-to-one matches of event times within ``tolerance``, nearest first.

    Returns the F1 score :math:`2PR/(P+R)` (precision :math:`P` = matched / detected, recall
    :math:`R` = matched / true; 0 when nothing matches) and the matched absolute errors.
    """
    det = check_shape(as_float_array(detected, "detected"), (None,), "detected")
    tru = check_shape(as_float_array(truth, "truth"), (None,), "truth")
    tol = check_positive(tolerance, "tolerance")
    order = np.argsort(det)
    det = det[order]
    used = np.zeros(len(det), dtype=bool)
    errors = []
    for t in tru:
        lo, hi = np.searchsorted(det, t - tol, "left"), np.searchsorted(det, t + tol, "right")
        cand = [k for k in range(lo, hi) if not used[k]]
        if cand:
            best = min(cand, key=lambda k: abs(det[k] - t))
            used[best] = True
            errors.append(abs(det[best] - t))
    tp = len(errors)
    if tp == 0:
        return 0.0, np.zeros(0)
    p, r = tp / len(det), tp / len(tru)
    return 2 * p * r / (p + r), np.array(errors)


def _median(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else float("nan")


def evaluate_physiology(physiology: Any, window_s: float = 60.0, step_s: float = 5.0) -> tuple[dict, dict]:
    """Score the indicators of a :class:`~hdtfusion.app.sim.physiology.SimulatedPhysiology`.

    Returns
    -------
    metrics : dict
        ``r_peak_f1``, ``r_peak_timing_error_median_ms``, ``rmssd_error_pct`` (median over
        windows) and ``rmssd_error_abs_p95_pct``, ``scr_f1``, ``scr_amplitude_error_median_pct``,
        and ``stress`` / ``rest``: median ``heart_rate_bpm``, ``rmssd_ms``, ``scr_rate_per_min``
        (NaN when the session has no stress episode).
    series : dict
        Per HRV window ``hrv_t`` (s), ``heart_rate_bpm``, ``rmssd_ms``, ``rmssd_true_ms``; per EDA
        window ``eda_t``, ``tonic_uS``, ``scr_rate_per_min``; ``scr_onsets_s``.
    """
    ph = physiology
    peaks = r_peaks(ph.ecg_uV, ph.ecg_hz)
    f1_r, err_r = match_events(peaks / ph.ecg_hz, ph.beats.times_s, 0.05)

    hrv = HrvWindow(window_s, step_s)
    out = []
    for stamp, rr in ph.notifications():
        out += hrv.push(rr, stamp)
    hrv_t = np.array([r.stamp for r in out])
    rmssd = np.array([r.rmssd_ms for r in out])
    sinus = ph.beats.sinus_s
    nn_end, nn = sinus[1:], np.diff(sinus)
    true = np.full(len(out), np.nan)
    for i, t in enumerate(hrv_t):
        sel = (nn_end > t - window_s) & (nn_end <= t)
        if sel.sum() >= 3:
            true[i] = hrv_time(nn[sel]).rmssd_ms
    err = 100.0 * (rmssd / true - 1.0)

    scr = scr_peaks(ph.eda_uS, ph.eda_hz)
    f1_s, _ = match_events(scr.onset_s, ph.scr_onsets_s, 1.0)
    amp_err = []
    for t, a in zip(ph.scr_onsets_s, ph.scr_amplitudes_uS):
        if len(scr):
            j = int(np.argmin(np.abs(scr.onset_s - t)))
            if abs(scr.onset_s[j] - t) <= 1.0:
                amp_err.append(100.0 * (scr.amplitude_uS[j] / a - 1.0))
    eda = EdaWindow(window_s, step_s, sampling_rate_hz=ph.eda_hz)
    chunk = int(ph.eda_hz)
    eout = []
    for k in range(0, len(ph.eda_uS), chunk):
        v = ph.eda_uS[k : k + chunk]
        eout += eda.push(v, (k + len(v) - 1) / ph.eda_hz)
    eda_t = np.array([r.stamp for r in eout])
    rate = np.array([r.scr_rate_per_min for r in eout])

    def where(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inside = np.zeros(t.shape, dtype=bool)
        touch = np.zeros(t.shape, dtype=bool)
        for a, b in ph.stress_s:
            inside |= (t - window_s >= a) & (t <= b)
            touch |= (t > a) & (t - window_s < b)
        return inside, ~touch

    hs, hr_rest = where(hrv_t)
    es, er = where(eda_t)
    hr = np.array([r.heart_rate_bpm for r in out])

    def group(h: np.ndarray, e: np.ndarray) -> dict[str, float]:
        return {"heart_rate_bpm": _median(hr[h]), "rmssd_ms": _median(rmssd[h]), "scr_rate_per_min": _median(rate[e])}

    metrics = {
        "r_peak_f1": f1_r,
        "r_peak_timing_error_median_ms": 1000.0 * float(np.median(err_r)) if len(err_r) else float("nan"),
        "rmssd_error_pct": _median(err),
        "rmssd_error_abs_p95_pct": float(np.nanpercentile(np.abs(err), 95)) if np.isfinite(err).any() else float("nan"),
        "scr_f1": f1_s,
        "scr_amplitude_error_median_pct": _median(np.abs(np.array(amp_err))),
        "beats": len(ph.beats.times_s),
        "ectopic_beats": int(ph.beats.ectopic.sum()),
        "scrs": len(ph.scr_onsets_s),
        "stress": group(hs, es),
        "rest": group(hr_rest, er),
    }
    series = {
        "hrv_t": hrv_t,
        "heart_rate_bpm": hr,
        "rmssd_ms": rmssd,
        "rmssd_true_ms": true,
        "eda_t": eda_t,
        "tonic_uS": np.array([r.tonic_uS for r in eout]),
        "scr_rate_per_min": rate,
        "scr_onsets_s": scr.onset_s,
    }
    return metrics, series
