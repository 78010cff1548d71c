r"""Synthetic physiology with known truth: beats, a 130 Hz ECG in µV, and skin conductance in µS.

- :func:`beat_series` draws heartbeats from a heart-rate curve with a low-frequency (0.1 Hz,
  baroreflex) and a high-frequency (respiratory) modulation of the RR interval and occasional
  premature ventricular beats with their compensatory pause.
- :func:`ecg_from_beats` renders them as the Polar H10 sends them (integer µV): a P-QRS-T template
  of Gaussians per beat (wide, tall, without P wave and with an inverted T for an ectopic beat),
  plus baseline wander, white noise, mains hum and bursts of muscle noise.
- :func:`eda_signal` sums a drifting tonic level and skin-conductance responses shaped as a
  Bateman function :math:`A\,(e^{-t/\tau_d} - e^{-t/\tau_r})/\max`, so each SCR's amplitude is
  exactly ``A`` and it peaks :data:`SCR_PEAK_S` after its onset.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["SCR_DECAY_S", "SCR_PEAK_S", "SCR_RISE_S", "Beats", "beat_series", "ecg_from_beats", "eda_signal"]

#: Rise and decay time constants of a synthetic SCR (s).
SCR_RISE_S = 0.75
SCR_DECAY_S = 4.0
#: Time from an SCR's onset to its peak (s): ln(τd/τr) τd τr / (τd - τr).
SCR_PEAK_S = float(np.log(SCR_DECAY_S / SCR_RISE_S) * SCR_DECAY_S * SCR_RISE_S / (SCR_DECAY_S - SCR_RISE_S))

# P, Q, R, S, T waves: (amplitude µV, centre s relative to R, width s)
_NORMAL = (
    (120.0, -0.16, 0.022),
    (-90.0, -0.028, 0.009),
    (1000.0, 0.0, 0.010),
    (-260.0, 0.030, 0.011),
    (280.0, 0.26, 0.045),
)
_ECTOPIC = ((-150.0, -0.045, 0.02), (1400.0, 0.0, 0.026), (-500.0, 0.075, 0.03), (-320.0, 0.32, 0.06))


@dataclass(frozen=True)
class Beats:
    """Heartbeats with their truth.

    Attributes
    ----------
    times_s : numpy.ndarray, shape (B,)
        R-peak times (s).
    ectopic : numpy.ndarray of bool, shape (B,)
        True for a premature ventricular beat.
    """

    times_s: np.ndarray
    ectopic: np.ndarray

    @property
    def rr_s(self) -> np.ndarray:
        """The B - 1 intervals between successive beats (s)."""
        return np.diff(self.times_s)


def beat_series(
    duration_s: float,
    heart_rate_bpm: Callable[[np.ndarray], np.ndarray] | float,
    rng: np.random.Generator,
    *,
    lf_ms: float = 25.0,
    hf_ms: float = 20.0,
    breathing_hz: float = 0.25,
    jitter_ms: float = 8.0,
    ectopic_per_min: float = 0.0,
) -> Beats:
    r"""Beats for ``duration_s`` seconds.

    The interval after beat ``n`` is
    :math:`RR_n = 60/HR(t_n) + a_{LF}\sin(2\pi\,0.1\,t_n) + a_{HF}\sin(2\pi f_b t_n) + \epsilon_n`
    (amplitudes in ms; :math:`\epsilon` white with ``jitter_ms``). An ectopic beat comes at 60-70 %
    of the normal interval and the next beat keeps the sinus rhythm (full compensatory pause).
    """
    if callable(heart_rate_bpm):
        hr = heart_rate_bpm
    else:
        constant = float(heart_rate_bpm)

        def hr(t: np.ndarray) -> np.ndarray:
            return np.full_like(t, constant)

    times, ectopic = [0.5 + rng.uniform(0, 0.5)], [False]
    p_ectopic = ectopic_per_min / 60.0
    while times[-1] < duration_s:
        t = times[-1]
        tt = np.array([t])
        rr = 60.0 / float(hr(tt)[0])
        rr += 1e-3 * (lf_ms * np.sin(2 * np.pi * 0.1 * t) + hf_ms * np.sin(2 * np.pi * breathing_hz * t))
        rr += 1e-3 * jitter_ms * rng.standard_normal()
        rr = max(rr, 0.3)
        if not ectopic[-1] and rng.uniform() < p_ectopic * rr:
            coupling = rr * rng.uniform(0.6, 0.7)
            times += [t + coupling, t + 2 * rr]
            ectopic += [True, False]
        else:
            times.append(t + rr)
            ectopic.append(False)
    ts = np.array(times)
    keep = ts < duration_s
    return Beats(ts[keep], np.array(ectopic)[keep])


def ecg_from_beats(
    beats: Beats,
    duration_s: float,
    rng: np.random.Generator,
    *,
    rate_hz: float = 130.0,
    noise_uV: float = 15.0,
    wander_uV: float = 250.0,
    mains_uV: float = 40.0,
    mains_hz: float = 50.0,
    bursts_per_min: float = 2.0,
    burst_uV: float = 120.0,
) -> np.ndarray:
    """The ECG of ``beats`` sampled at ``rate_hz``, integer µV (sample ``k`` at ``k / rate_hz``)."""
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    x = np.zeros_like(t)
    for tb, ect in zip(beats.times_s, beats.ectopic):
        lo, hi = np.searchsorted(t, [tb - 0.4, tb + 0.6])
        d = t[lo:hi] - tb
        for a, c, w in _ECTOPIC if ect else _NORMAL:
            x[lo:hi] += a * np.exp(-0.5 * ((d - c) / w) ** 2)
    x += wander_uV * (0.6 * np.sin(2 * np.pi * 0.05 * t + rng.uniform(0, 6)) + 0.4 * np.sin(2 * np.pi * 0.3 * t))
    x += noise_uV * rng.standard_normal(len(t))
    x += mains_uV * np.sin(2 * np.pi * mains_hz * t + rng.uniform(0, 6))
    n_bursts = rng.poisson(bursts_per_min * duration_s / 60.0)
    for start in rng.uniform(0, duration_s, n_bursts):
        lo, hi = np.searchsorted(t, [start, start + rng.uniform(0.5, 2.0)])
        x[lo:hi] += burst_uV * rng.standard_normal(hi - lo)
    return np.rint(x).astype(np.int64)


def eda_signal(
    duration_s: float,
    rate_hz: float,
    onsets_s: np.ndarray,
    amplitudes_uS: np.ndarray,
    rng: np.random.Generator,
    *,
    tonic_uS: float = 4.0,
    drift_uS: float = 0.8,
    noise_uS: float = 0.003,
) -> tuple[np.ndarray, np.ndarray]:
    """Skin conductance (µS) at ``rate_hz`` with SCRs at ``onsets_s``; returns ``(eda, tonic)``."""
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    phase = rng.uniform(0, 2 * np.pi, 2)
    tonic = tonic_uS + drift_uS * (
        0.7 * np.sin(2 * np.pi * t / max(duration_s, 1.0) + phase[0]) + 0.3 * np.sin(2 * np.pi * t / 97.0 + phase[1])
    )
    peak = np.exp(-SCR_PEAK_S / SCR_DECAY_S) - np.exp(-SCR_PEAK_S / SCR_RISE_S)
    x = tonic.copy()
    for onset, amp in zip(onsets_s, amplitudes_uS):
        lo = np.searchsorted(t, onset)
        d = t[lo:] - onset
        x[lo:] += amp * (np.exp(-d / SCR_DECAY_S) - np.exp(-d / SCR_RISE_S)) / peak
    x += noise_uS * rng.standard_normal(len(t))
    return x, tonic
