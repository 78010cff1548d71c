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
from scipy.ndimage import uniform_filter1d

__all__ = [
    "SCR_DECAY_S",
    "SCR_PEAK_S",
    "SCR_RISE_S",
    "STRESS_PHASE",
    "Beats",
    "SimulatedPhysiology",
    "beat_series",
    "ecg_from_beats",
    "eda_signal",
    "simulate_physiology",
    "stress_episodes",
]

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
    sinus_s : numpy.ndarray, shape (B,)
        The sinus rhythm's beat times: equal to ``times_s`` except at ectopic beats.
    """

    times_s: np.ndarray
    ectopic: np.ndarray
    sinus_s: np.ndarray

    @property
    def nn_s(self) -> np.ndarray:
        """The true normal-to-normal intervals.

        Between the sinus beats, an ectopic beat put back where the sinus beat it replaced would have been
        (s).
        """
        return np.diff(self.sinus_s)

    @property
    def rr_s(self) -> np.ndarray:
        """The B - 1 intervals between successive beats (s)."""
        return np.diff(self.times_s)


def beat_series(
    duration_s: float,
    heart_rate_bpm: Callable[[np.ndarray], np.ndarray] | float,
    rng: np.random.Generator,
    *,
    lf_ms: Callable[[float], float] | float = 25.0,
    hf_ms: Callable[[float], float] | float = 20.0,
    breathing_hz: float = 0.25,
    jitter_ms: float = 8.0,
    ectopic_per_min: float = 0.0,
) -> Beats:
    r"""Beats for ``duration_s`` seconds.

    The interval after beat ``n`` is
    :math:`RR_n = 60/HR(t_n) + a_{LF}\sin(2\pi\,0.1\,t_n) + a_{HF}\sin(2\pi f_b t_n) + \epsilon_n`
    (amplitudes in ms; :math:`\epsilon` white with ``jitter_ms``). An ectopic beat comes at 60-70 %
    of the normal interval and the next beat keeps the sinus rhythm (full compensatory pause).

    Parameters
    ----------
    duration_s : float
        Seconds.
    heart_rate_bpm : float or callable
        The heart rate, or a function of time.
    rng : numpy.random.Generator
        The random source.
    lf_ms, hf_ms : float or callable
        The LF and HF modulations' amplitudes (ms), or functions of time.
    breathing_hz : float
        The HF modulation's frequency.
    jitter_ms : float
        White jitter, ms.
    ectopic_per_min : float
        Premature beats per minute.

    Returns
    -------
    Beats
        The beats and their truth.
    """
    if callable(heart_rate_bpm):
        hr = heart_rate_bpm
    else:
        constant = float(heart_rate_bpm)

        def hr(t: np.ndarray) -> np.ndarray:
            return np.full_like(t, constant)

    lf, hf = _as_function(lf_ms), _as_function(hf_ms)
    times, sinus, ectopic = [0.5 + rng.uniform(0, 0.5)], [], [False]
    sinus.append(times[0])
    p_ectopic = ectopic_per_min / 60.0
    while times[-1] < duration_s:
        t = sinus[-1]
        rr = 60.0 / float(hr(np.array([t]))[0])
        rr += 1e-3 * (lf(t) * np.sin(2 * np.pi * 0.1 * t) + hf(t) * np.sin(2 * np.pi * breathing_hz * t))
        rr += 1e-3 * jitter_ms * rng.standard_normal()
        rr = max(rr, 0.3)
        if not ectopic[-1] and rng.uniform() < p_ectopic * rr:
            times.append(t + rr * rng.uniform(0.6, 0.7))  # premature; the sinus beat it replaces
            sinus.append(t + rr)
            ectopic.append(True)
        else:
            times.append(t + rr)
            sinus.append(t + rr)
            ectopic.append(False)
    ts = np.array(times)
    keep = ts < duration_s
    return Beats(ts[keep], np.array(ectopic)[keep], np.array(sinus)[keep])


def _as_function(value: Callable[[float], float] | float) -> Callable[[float], float]:
    if callable(value):
        return value
    constant = float(value)
    return lambda _t: constant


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
    """Return the ECG of ``beats`` sampled at ``rate_hz``, integer µV (sample ``k`` at ``k / rate_hz``).

    Parameters
    ----------
    beats : Beats
        The beats.
    duration_s : float
        Seconds.
    rng : numpy.random.Generator
        The random source.
    rate_hz : float
        The sampling rate.
    noise_uV, wander_uV, mains_uV : float
        White noise, baseline wander and mains interference, µV.
    mains_hz : float
        The mains frequency.
    bursts_per_min : float
        Bursts of electrode noise per minute.
    burst_uV : float
        Their amplitude.

    Returns
    -------
    ndarray of int
        µV.
    """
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
    tonic_extra_uS: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Skin conductance (µS) at ``rate_hz`` with SCRs at ``onsets_s``; returns ``(eda, tonic)``.

    The tonic level is ``tonic_uS`` plus a slow drift of about ``drift_uS`` (plus
    ``tonic_extra_uS``, one value per sample, when given).

    Parameters
    ----------
    duration_s : float
        Seconds.
    rate_hz : float
        The sampling rate.
    onsets_s : ndarray
        The SCRs' onsets.
    amplitudes_uS : ndarray
        Their amplitudes.
    rng : numpy.random.Generator
        The random source.
    tonic_uS : float
        The tonic level.
    drift_uS : float
        Its drift.
    noise_uS : float
        White noise.
    tonic_extra_uS : ndarray, optional
        As above.

    Returns
    -------
    eda : ndarray
        µS.
    tonic : ndarray
        The true tonic level, µS.
    """
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    phase = rng.uniform(0, 2 * np.pi, 2)
    tonic = tonic_uS + drift_uS * (
        0.7 * np.sin(2 * np.pi * t / 900.0 + phase[0]) + 0.3 * np.sin(2 * np.pi * t / 97.0 + phase[1])
    )
    peak = np.exp(-SCR_PEAK_S / SCR_DECAY_S) - np.exp(-SCR_PEAK_S / SCR_RISE_S)
    if tonic_extra_uS is not None:
        tonic = tonic + tonic_extra_uS
    x = tonic.copy()
    reach = int(15 * SCR_DECAY_S * rate_hz)  # e^-15 of the peak: nothing left
    for onset, amp in zip(onsets_s, amplitudes_uS):
        lo = np.searchsorted(t, onset)
        d = t[lo : lo + reach] - onset
        x[lo : lo + reach] += amp * (np.exp(-d / SCR_DECAY_S) - np.exp(-d / SCR_RISE_S)) / peak
    x += noise_uS * rng.standard_normal(len(t))
    return x, tonic


#: Where in each assembly cycle the simulated worker is under time pressure (fractions of the cycle).
STRESS_PHASE = (0.45, 0.62)
#: Heart rate at rest and its rise with each activity (bpm; the codes of SimulatedSession.ACTIVITIES).
REST_HR_BPM = 68.0
ACTIVITY_HR_BPM = {0: 12.0, 1: 6.0, 2: 7.0, 3: 8.0, 4: 2.0, 5: 4.0}
STRESS_HR_BPM = 14.0
#: SCRs per minute at rest and under stress.
SCR_PER_MIN = (2.0, 8.0)


@dataclass(frozen=True)
class SimulatedPhysiology:
    """The simulated worker's physiology and its truth; times in s from the session's start.

    Attributes
    ----------
    beats : Beats
        The heartbeats (with their sinus rhythm, the truth of HRV).
    ecg_uV, ecg_hz : the Polar H10's ECG stream (sample ``k`` at ``k / ecg_hz``).
    rr_s, rr_notified_s : the strap's RR values (s, in 1/1024 s steps) and when each one's
        notification came (one notification a second, with the beats of that second).
    eda_uS, eda_hz, eda_tonic_uS : skin conductance as the PLUX sends it, and its true tonic level.
    scr_onsets_s, scr_amplitudes_uS : the true SCRs.
    stress_s : (E, 2) start and end of each stress episode.
    """

    beats: Beats
    ecg_uV: np.ndarray
    ecg_hz: float
    rr_s: np.ndarray
    rr_notified_s: np.ndarray
    eda_uS: np.ndarray
    eda_hz: float
    eda_tonic_uS: np.ndarray
    scr_onsets_s: np.ndarray
    scr_amplitudes_uS: np.ndarray
    stress_s: np.ndarray

    def notifications(self) -> list[tuple[float, np.ndarray]]:
        """Return the strap's Heart Rate notifications: ``(time, RR values in s)``, in time order.

        Returns
        -------
        list of (float, ndarray)
            As above.
        """
        notified, first = np.unique(self.rr_notified_s, return_index=True)
        bounds = np.r_[first, len(self.rr_s)]
        return [(float(t), self.rr_s[bounds[i] : bounds[i + 1]]) for i, t in enumerate(notified)]

    def chunks(self, start: float) -> list[tuple[float, str, dict]]:
        """Return the signals as the devices deliver them, stamped from ``start`` (Unix s).

        The Polar H10's ECG in chunks of 73 samples (stream ``ecg``) and its RR notifications (``rr``), the
        PLUX EDA in chunks of 0.1 s (``ch1_eda``); ``(stamp of the last sample, stream, fields)`` in stamp
        order, the fields those of the adapters' signal items.

        Parameters
        ----------
        start : float
            The session's start, Unix seconds.

        Returns
        -------
        list of (float, str, dict)
            ``(stamp, stream, SignalChunk fields)`` in time order.
        """
        out = []
        n = 73
        for k in range(0, len(self.ecg_uV) - n + 1, n):
            stamps = start + np.arange(k, k + n) / self.ecg_hz
            fields = {"sensor": "polar_h10_ecg", "unit": "uV", "stamps": stamps, "values": self.ecg_uV[k : k + n]}
            out.append((float(stamps[-1]), "ecg", dict(fields, sample_rate=self.ecg_hz)))
        for t, rr in self.notifications():
            fields = {"sensor": "polar_h10_rr", "unit": "s", "stamps": np.full(len(rr), start + t), "values": rr}
            out.append((start + t, "rr", dict(fields, sample_rate=0.0)))
        m = max(1, int(self.eda_hz // 10))
        for k in range(0, len(self.eda_uS) - m + 1, m):
            stamps = start + np.arange(k, k + m) / self.eda_hz
            fields = {"sensor": "biosignalsplux_eda", "unit": "uS", "stamps": stamps, "values": self.eda_uS[k : k + m]}
            out.append((float(stamps[-1]), "ch1_eda", dict(fields, sample_rate=self.eda_hz, gaps=0)))
        out.sort(key=lambda e: e[0])
        return out


def stress_episodes(duration_s: float, cycle_s: float) -> np.ndarray:
    """(E, 2) episodes: :data:`STRESS_PHASE` of every cycle that fits in the session.

    Parameters
    ----------
    duration_s : float
        The session's length.
    cycle_s : float
        The cycle's length.

    Returns
    -------
    ndarray, shape (E, 2)
        Each episode's start and end, seconds.
    """
    lo, hi = STRESS_PHASE
    starts = np.arange(0.0, duration_s, cycle_s)
    ep = np.stack([starts + lo * cycle_s, np.minimum(starts + hi * cycle_s, duration_s)], axis=1)
    return ep[ep[:, 0] < ep[:, 1]]


def simulate_physiology(
    duration_s: float,
    cycle_s: float,
    activity_t: np.ndarray,
    activity: np.ndarray,
    rng: np.random.Generator,
    *,
    eda_hz: float = 1000.0,
) -> SimulatedPhysiology:
    """Simulate a worker's heart and skin over a session.

    Heart and skin of a worker doing ``activity`` (codes over ``activity_t``, s), with stress
    episodes in every cycle: heart rate follows the workload and stress with a 20 s lag, the
    respiratory (HF) modulation shrinks under stress, premature beats come about once a minute,
    and SCRs come as a Poisson process of :data:`SCR_PER_MIN` with the tonic level raised by stress.

    Parameters
    ----------
    duration_s : float
        Seconds.
    cycle_s : float
        The assembly cycle's length.
    activity_t : ndarray
        The activity's times, s.
    activity : ndarray of int
        The activity codes.
    rng : numpy.random.Generator
        The random source.
    eda_hz : float
        The EDA's sampling rate.

    Returns
    -------
    SimulatedPhysiology
        The signals and their truth.
    """
    stress = stress_episodes(duration_s, cycle_s)
    grid = np.arange(0.0, duration_s + 2.0, 1.0)
    codes = np.round(np.interp(grid, activity_t, activity)).astype(int)
    load = np.array([ACTIVITY_HR_BPM.get(int(c), 0.0) for c in codes])
    under = np.zeros(grid.shape, dtype=bool)
    for a, b in stress:
        under |= (grid >= a) & (grid < b)
    target = REST_HR_BPM + load + STRESS_HR_BPM * under
    hr = np.empty_like(target)
    hr[0] = target[0]
    alpha = 1.0 - np.exp(-1.0 / 20.0)
    for k in range(1, len(target)):
        hr[k] = hr[k - 1] + alpha * (target[k] - hr[k - 1])
    calm = 1.0 - 0.55 * uniform_filter1d(under.astype(float), 15, mode="nearest")

    beats = beat_series(
        duration_s,
        lambda t: np.interp(t, grid, hr),
        rng,
        lf_ms=lambda t: 22.0 * float(np.interp(t, grid, calm)),
        hf_ms=lambda t: 24.0 * float(np.interp(t, grid, calm)),
        ectopic_per_min=1.0,
    )
    ecg = ecg_from_beats(beats, duration_s, rng)
    # the strap: one notification a second, with the RR of the beats of that second (1/1024 s)
    ends = beats.times_s[1:]
    rr = np.round(np.diff(beats.times_s) * 1024.0) / 1024.0
    notified = np.ceil(ends)
    keep = notified < duration_s
    # SCRs: more under stress; amplitudes log-normal around 0.25 µS, within 0.05-1 µS
    onsets: list[float] = []
    t = rng.exponential(60.0 / SCR_PER_MIN[0])
    while t < duration_s - 5.0:
        onsets.append(t)
        rate = SCR_PER_MIN[1] if any(a <= t < b for a, b in stress) else SCR_PER_MIN[0]
        t += max(3.0, rng.exponential(60.0 / rate))
    on = np.array(onsets)
    amps = np.clip(rng.lognormal(np.log(0.25), 0.6, len(on)), 0.05, 1.0)
    n_eda = int(duration_s * eda_hz)
    t_eda = np.arange(n_eda) / eda_hz
    raised = np.interp(t_eda, grid, uniform_filter1d(under.astype(float), 30, mode="nearest"))
    eda, tonic = eda_signal(duration_s, eda_hz, on, amps, rng, tonic_extra_uS=0.8 * raised)
    return SimulatedPhysiology(
        beats=beats,
        ecg_uV=ecg,
        ecg_hz=130.0,
        rr_s=rr[keep],
        rr_notified_s=notified[keep],
        eda_uS=eda,
        eda_hz=float(eda_hz),
        eda_tonic_uS=tonic,
        scr_onsets_s=on,
        scr_amplitudes_uS=amps,
        stress_s=stress,
    )
