"""The physiological part of ``hdtfusion wellbeing``: HRV and EDA of a whole recording.

The recording's signal streams are found by unit: RR intervals in seconds on a topic ending in
``rr`` (the Polar H10's own), an ECG in µV or mV (its R peaks are found when there is no RR
stream), and skin conductance in µS (the PLUX EDA channel). They are windowed as a live session
windows them (:class:`~hdtfusion.physio.HrvWindow`, :class:`~hdtfusion.physio.EdaWindow`) and,
for the whole recording, cleaned and summarised once.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import physio
from ..errors import InputError
from ..physio._checks import are_seconds
from ..physio.rr import breaks_after
from ..progress import stage
from .tables import EDA_NAMES, HRV_NAMES, write_table

log = logging.getLogger(__name__)

__all__ = ["PhysiologyResult", "physiology_lines", "physiology_of_recording", "write_physiology"]


@dataclass
class PhysiologyResult:
    """What a recording's physiological streams tell (any part None when its stream is absent)."""

    window_s: float = 60.0
    hrv_topic: str = ""
    hrv_from: str = ""  # "rr" (the strap's) or "ecg" (R peaks found here)
    hrv: dict[str, np.ndarray] | None = None  # per window: stamp and HRV_NAMES
    hrv_whole: dict[str, Any] = field(default_factory=dict)
    eda_topic: str = ""
    eda: dict[str, np.ndarray] | None = None  # per window: stamp and EDA_NAMES
    eda_whole: dict[str, Any] = field(default_factory=dict)
    eda_series: tuple[np.ndarray, np.ndarray] | None = None  # (stamps, µS), decimated for figures
    scr_onsets: np.ndarray | None = None  # host stamps
    #: Chunks left out of the windows, by topic: their stamps were not seconds, went back or jumped.
    skipped: Counter[str] = field(default_factory=Counter)
    #: Samples left out (RR values that are not seconds) or filled in from their neighbours (ECG and
    #: EDA samples that are not finite), by topic.
    masked: Counter[str] = field(default_factory=Counter)
    #: The relative heart rate's ends (bpm) and where they came from ("given", "the lowest 5-minute
    #: median", "Tanaka from age 40"); NaN and "" when not known (then no ``hrr_pct``).
    hr_rest: float = float("nan")
    hr_rest_from: str = ""
    hr_max: float = float("nan")
    hr_max_from: str = ""

    def __bool__(self) -> bool:
        """Tell whether there is any physiology."""
        return self.hrv is not None or self.eda is not None


def signal_topics(path: Any) -> dict[str, str]:
    """Return the recording's physiological topics by what they hold (``rr``, ``ecg``, ``eda``).

    The first of each kind, told by its first chunk's unit and names.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.

    Returns
    -------
    dict of str to str
        As above.
    """
    from hdtfusion.adapters import mcap_io

    found: dict[str, str] = {}
    for t in mcap_io.topics(path, time_ranges=False):
        if t.understood != "signal" or t.count == 0:
            continue
        first = next(iter(mcap_io.read_signals(path, t.topic)), None)
        if first is None:
            continue
        unit = first["unit"]
        if unit == "s" and t.topic.endswith("rr"):
            found.setdefault("rr", t.topic)
        elif unit in ("uV", "mV") and "ecg" in (t.topic + first["sensor"]).lower():
            found.setdefault("ecg", t.topic)
        elif unit == "uS":
            found.setdefault("eda", t.topic)
    return found


def _whole(chunks: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Return the stamps and the samples of a one-channel signal topic's chunks, end to end."""
    stamps = np.concatenate([np.asarray(c["stamps"], dtype=float) for c in chunks])
    return stamps, np.concatenate([np.asarray(c["values"], dtype=float).reshape(-1) for c in chunks])


def _table(results: list, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """One column per name: integers for the counts (``n_beats``, ``scr_count``, ...), floats else."""
    rows = [r.as_dict() for r in results]
    return {n: np.array([r[n] for r in rows], dtype=_KIND.get(n, float)) for n in ("stamp", *names)}


#: The integer columns of the window tables (the rest are floats).
_KIND = {"n_beats": np.int64, "n_artefacts": np.int64, "scr_count": np.int64, "n_samples": np.int64}


def physiology_of_recording(
    path: Any,
    *,
    window_s: float = 60.0,
    step_s: float = 5.0,
    progress: bool = True,
    signals: dict[str, list[dict]] | None = None,
    kinds: dict[str, str] | None = None,
    hr_rest: float | None = None,
    hr_max: float | None = None,
    age: float | None = None,
) -> PhysiologyResult:
    """HRV and EDA of a recording, windowed and whole; empty (false) when it has no such stream.

    Bad samples are handled as a live session handles them: RR values that are not seconds are left
    out, non-finite ECG and EDA samples filled in from their neighbours, chunks whose stamps a window
    refuses left out; each is counted (``masked``, ``skipped``) and said in the report.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    window_s, step_s : float
        The windows and their step, seconds.
    progress : bool
        Show progress lines.
    signals : dict, optional
        The chunks of the recording's signal topics, already read (``mcap_io.read_streams``, in the
        pass that reads the skeletons too); read here, in one pass, when not given.
    kinds : dict, optional
        Its physiological topics by kind, as :func:`signal_topics` gives them (found here when not
        given).
    hr_rest, hr_max : float, optional
        The resting and maximal heart rates (bpm) of the relative heart rate; by default the lowest
        5-minute median of the windows' heart rate, and ``208 - 0.7 age`` (Tanaka) with ``age``.
    age : float, optional
        The person's age in years, for ``hr_max``. Without ``hr_max`` or ``age`` the relative
        heart rate is not computed (:mod:`hdtfusion.physio.workload`).

    Returns
    -------
    PhysiologyResult
        As above.
    """
    from hdtfusion.adapters import mcap_io

    res = PhysiologyResult(window_s=float(window_s))
    found = signal_topics(path) if kinds is None else kinds
    if signals is None or not set(found.values()) <= signals.keys():
        signals = mcap_io.read_streams(path, signals=sorted(set(found.values()))).signals
    if "rr" in found or "ecg" in found:
        hrv = physio.HrvWindow(window_s, step_s)
        out: list[physio.HrvIndicators] = []
        if "rr" in found:
            res.hrv_topic, res.hrv_from = found["rr"], "rr"
            with stage(f"HRV from {found['rr']}", enabled=progress):
                rr_all, breaks = _rr_windows(signals[found["rr"]], found["rr"], res, hrv, out), None
        else:
            res.hrv_topic, res.hrv_from = found["ecg"], "ecg"
            with stage(f"R peaks of {found['ecg']}", enabled=progress):
                rr_all, breaks = _ecg_windows(signals[found["ecg"]], found["ecg"], res, hrv, out)
        res.hrv = _table(out, HRV_NAMES)
        _relative_heart_rate(res, hr_rest, hr_max, age)
        if rr_all.size >= 3:
            clean = physio.clean_rr(rr_all, breaks=breaks)
            res.hrv_whole["cleaning"] = clean
            res.hrv_whole["time"] = physio.hrv_time(clean.nn_s, breaks=clean.breaks)
            try:
                res.hrv_whole["frequency"] = physio.hrv_frequency(clean.nn_s, breaks=clean.breaks)
            except InputError:
                pass
            res.hrv_whole["nonlinear"] = physio.hrv_nonlinear(clean.nn_s, breaks=clean.breaks)
    if "eda" in found:
        res.eda_topic = found["eda"]
        with stage(f"EDA of {found['eda']}", enabled=progress):
            _eda(signals[found["eda"]], found["eda"], res, window_s, step_s)
    return res


def _relative_heart_rate(res: PhysiologyResult, hr_rest: float | None, hr_max: float | None, age: float | None) -> None:
    """Add ``hrr_pct`` to the HRV windows and the cardiovascular load to the whole, when both ends are known."""
    assert res.hrv is not None
    hr, t = res.hrv["heart_rate_bpm"], res.hrv["stamp"]
    if hr_rest is not None:
        res.hr_rest, res.hr_rest_from = float(hr_rest), "given"
    else:
        res.hr_rest = physio.resting_heart_rate(hr, t)
        res.hr_rest_from = f"the lowest {physio.workload.REST_WINDOW_S / 60:g}-minute median of the recording"
    _, top = physio.workload.heart_rate_ends(hr_max=hr_max, age=age)
    if top is not None:
        res.hr_max = top
        res.hr_max_from = "given" if hr_max is not None else f"208 - 0.7 x age {age:g} (Tanaka)"
    if np.isfinite(res.hr_rest) and np.isfinite(res.hr_max):
        res.hrv["hrr_pct"] = physio.relative_heart_rate(hr, hr_rest=res.hr_rest, hr_max=res.hr_max)
        res.hrv_whole["cardiovascular_load_pct"] = physio.cardiovascular_load(res.hrv["hrr_pct"])


def _rr_windows(chunks: list[dict], topic: str, res: PhysiologyResult, hrv: physio.HrvWindow, out: list) -> np.ndarray:
    """Return the strap's RR values through the window; all the values taken, end to end."""
    taken = []
    for c in chunks:
        rr = _valid_rr(res, topic, np.asarray(c["values"], dtype=float).reshape(-1))
        if rr.size and _pushed(res, topic, out, hrv.push, rr, float(np.max(c["stamps"]))):
            taken.append(rr)
    return np.concatenate(taken) if taken else np.zeros(0)


def _ecg_windows(
    chunks: list[dict], topic: str, res: PhysiologyResult, hrv: physio.HrvWindow, out: list
) -> tuple[np.ndarray, np.ndarray | None]:
    """R peaks of the whole ECG, their intervals through the window.

    Returns the intervals taken, end to end, and where one does not follow the one before (a gap
    in the stream left out between them), or None when none is left out.
    """
    if not chunks:
        res.hrv_whole["r_peaks"] = 0
        return np.zeros(0), None
    stamps, ecg = _whole(chunks)
    ecg = _filled(res, topic, ecg)
    if ecg.size < 3:
        res.hrv_whole["r_peaks"] = 0
        return np.zeros(0), None
    rate: float = float(chunks[0]["sample_rate"]) or 1.0 / float(np.median(np.diff(stamps)))
    processed = physio.ecg_process(ecg, rate)  # the one pipeline: peaks, polarity, per-beat quality
    beats = stamps[processed.peaks]
    res.hrv_whole["ecg_quality"] = processed.quality
    res.hrv_whole["polarity"] = processed.polarity
    rr = np.diff(beats)
    q = processed.quality.quality
    q_rr = np.fmin(q[:-1], q[1:])  # an interval is as good as the worse of its two beats
    ok = (rr > 0.25) & (rr < 3.0)  # across a gap in the stream there is no interval
    for r, end, qi in zip(rr[ok], beats[1:][ok], q_rr[ok]):
        _pushed(res, topic, out, lambda v, s, qi=qi: hrv.push(v, s, quality=[qi]), r, float(end))
    res.hrv_whole["r_peaks"] = len(beats)
    return rr[ok], breaks_after(ok)


def _eda(chunks: list[dict], topic: str, res: PhysiologyResult, window_s: float, step_s: float) -> None:
    """Return the EDA windows, and the SCRs and tonic level of the whole signal."""
    if not chunks:
        return
    window = physio.EdaWindow(window_s, step_s, sampling_rate_hz=float(chunks[0]["sample_rate"]) or None)
    eda_out: list[physio.EdaIndicators] = []
    kept = []
    parts = [
        (_filled(res, topic, np.asarray(c["values"], float).reshape(-1)), np.asarray(c["stamps"], float))
        for c in chunks
    ]
    for run in _contiguous_runs(parts):
        # a run of contiguous chunks goes in as one push (the same windows: the window's results depend
        # on the samples, not on how they were cut); a run the window refuses, chunk by chunk as they came
        if len(run) > 1:
            try:
                eda_out += window.push(np.concatenate([v for _, v, _ in run]), np.concatenate([t for _, _, t in run]))
            except InputError:
                pass
            else:
                kept += [dict(chunks[i], values=v) for i, v, _ in run]
                continue
        for i, v, t in run:
            if v.size and _pushed(res, topic, eda_out, window.push, v, t):
                kept.append(dict(chunks[i], values=v))
    res.eda = _table(eda_out, EDA_NAMES)
    if not kept:
        return
    stamps, eda = _whole(kept)
    fs = window.sampling_rate_hz or 1.0
    scr = physio.scr_peaks(eda, fs)
    res.scr_onsets = stamps[0] + scr.onset_s
    minutes = (stamps[-1] - stamps[0]) / 60.0
    res.eda_whole = {
        "scr_count": len(scr),
        "scr_rate_per_min": len(scr) / minutes if minutes > 0 else float("nan"),
        "scr_amplitude_median_uS": float(np.median(scr.amplitude_uS)) if len(scr) else float("nan"),
        "tonic_median_uS": float(np.median(physio.eda_components(eda, fs).tonic_uS)),
        "rate_hz": fs,
        "minutes": minutes,
    }
    k = max(1, eda.size // 8000)
    res.eda_series = (stamps[::k], eda[::k])


#: The largest step (s) between one chunk's last stamp and the next's first that still joins them into one push.
CONTIGUOUS_S = 1.0


def _contiguous_runs(parts: list[tuple[np.ndarray, np.ndarray]]) -> list[list[tuple[int, np.ndarray, np.ndarray]]]:
    """Group consecutive chunks ``(values, stamps)`` whose stamps increase and follow each other.

    Each run is a list of ``(index, values, stamps)``; a chunk whose stamps do not increase, or that
    starts more than :data:`CONTIGUOUS_S` after the last one ended, starts a new run. The first chunk
    is a run of its own: a window's first push sets where its steps begin.
    """
    runs: list[list[tuple[int, np.ndarray, np.ndarray]]] = []
    last = -np.inf
    for i, (v, t) in enumerate(parts):
        ordered = t.size == v.size and t.size > 0 and bool(np.all(np.diff(t) > 0))
        if not (ordered and last < t[0] <= last + CONTIGUOUS_S) or len(runs) < 2:
            runs.append([])
        runs[-1].append((i, v, t))
        last = float(t[-1]) if ordered else np.inf
    return runs


def _valid_rr(res: PhysiologyResult, topic: str, rr: np.ndarray) -> np.ndarray:
    """Return the RR values that are seconds, warning of the others.

    The RR values that are seconds (:func:`hdtfusion.physio._checks.are_seconds`, the rule every
    physiology function applies); the others are counted in ``res.masked``.
    """
    ok = are_seconds(rr)
    if not ok.all():
        res.masked[topic] += int((~ok).sum())
    return rr[ok]


def _filled(res: PhysiologyResult, topic: str, x: np.ndarray) -> np.ndarray:
    """``x`` with its non-finite samples filled in linearly from their finite neighbours (counted in ``res.masked``).

    Empty when no sample is finite.
    """
    ok = np.isfinite(x)
    if ok.all():
        return x
    res.masked[topic] += int((~ok).sum())
    if not ok.any():
        return x[:0]
    idx = np.arange(x.size)
    return np.interp(idx, idx[ok], x[ok])


def _pushed(res: PhysiologyResult, topic: str, out: list, push: Any, values: np.ndarray, stamps: Any) -> bool:
    """One chunk into a window (its results onto ``out``).

    A chunk the window refuses (a stamp that is not seconds, goes back or jumps, values out of range) is
    counted in ``res.skipped``, logged, and left out, as a live session does.
    """
    try:
        out += push(values, stamps)
    except InputError as exc:
        res.skipped[topic] += 1
        log.warning("%s: a chunk was left out: %s", topic, exc)
        return False
    return True


def _f(x: Any, fmt: str = ".1f") -> str:
    return "-" if x is None or not np.isfinite(x) else format(x, fmt)


def physiology_lines(res: PhysiologyResult) -> list[str]:
    """Return the report's sections on HRV and EDA (Markdown lines).

    Parameters
    ----------
    res : PhysiologyResult
        The physiology of a recording.

    Returns
    -------
    list of str
        The Markdown lines.
    """
    lines: list[str] = []
    for topic, n in res.masked.items():
        what = (
            "were not seconds and were left out"
            if topic == res.hrv_topic and res.hrv_from == "rr"
            else ("were not finite and were filled in from their neighbours")
        )
        lines += ["", f"{n:,} sample{'s' if n > 1 else ''} of `{topic}` {what}."]
    for topic, n in res.skipped.items():
        lines += [
            "",
            f"{n:,} chunk{'s' if n > 1 else ''} of `{topic}` were left out: their stamps were not "
            "seconds, went back in time or jumped by more than a day (see the log).",
        ]
    if res.hrv is not None:
        w = res.hrv
        where = "the strap's RR values" if res.hrv_from == "rr" else "R peaks found in the ECG"
        lines += ["", "## Heart-rate variability", "", f"From {where} (`{res.hrv_topic}`)."]
        if "time" in res.hrv_whole:
            t, clean = res.hrv_whole["time"], res.hrv_whole["cleaning"]
            kinds = ", ".join(f"{k} {clean.count(k)}" for k in physio.KINDS if clean.count(k)) or "none"
            lines += [
                f"{t.n:,} NN intervals after correcting the artefacts ({kinds}).",
                "",
                "| whole recording | value |",
                "|---|---|",
                f"| mean heart rate | {t.mean_hr_bpm:.1f} bpm |",
                f"| SDNN | {t.sdnn_ms:.1f} ms |",
                f"| RMSSD | {t.rmssd_ms:.1f} ms |",
                f"| pNN50 | {t.pnn50:.1f} % |",
            ]
            f = res.hrv_whole.get("frequency")
            if f is not None:
                lines += [
                    f"| LF power (0.04-0.15 Hz) | {_f(f.lf_ms2, '.0f')} ms² |",
                    f"| HF power (0.15-0.4 Hz) | {_f(f.hf_ms2, '.0f')} ms² |",
                    f"| LF/HF | {_f(f.lf_hf, '.2f')} |",
                ]
            nl = res.hrv_whole.get("nonlinear")
            if nl is not None:
                lines += [
                    f"| Poincaré SD1 / SD2 | {_f(nl.sd1_ms, '.1f')} / {_f(nl.sd2_ms, '.1f')} ms |",
                    f"| DFA α1 (4-16 beats) | {_f(nl.dfa_alpha1, '.2f')} |",
                    f"| sample entropy (m 2, r 0.2 SD) | {_f(nl.sample_entropy, '.2f')} |",
                ]
            q = res.hrv_whole.get("ecg_quality")
            if q is not None:
                lines += [
                    f"| ECG beats of good quality (template correlation ≥ {physio.quality.GOOD}) | "
                    f"{_f(100 * q.share_good(), '.1f')} % |",
                    f"| QRS polarity used | {res.hrv_whole['polarity']} |",
                ]
        hr, rm = w["heart_rate_bpm"], w["rmssd_ms"]
        if np.isfinite(hr).any():
            lines += [
                "",
                f"Over {len(hr)} windows of {res.window_s:g} s: heart rate {np.nanmedian(hr):.0f} bpm (5-95 %: "
                f"{np.nanpercentile(hr, 5):.0f}-{np.nanpercentile(hr, 95):.0f}), RMSSD {np.nanmedian(rm):.0f} ms "
                f"({np.nanpercentile(rm, 5):.0f}-{np.nanpercentile(rm, 95):.0f}). Short-term HRV of one minute "
                "describes that minute's autonomic state; it is no diagnosis.",
            ]
        lines += _workload_lines(res)
    if res.eda is not None:
        e = res.eda_whole
        lines += [
            "",
            "## Electrodermal activity",
            "",
            f"From `{res.eda_topic}` ({e['rate_hz']:g} Hz, {e['minutes']:.1f} min): {e['scr_count']} skin-conductance "
            f"responses ({_f(e['scr_rate_per_min'], '.2f')} per minute, median amplitude "
            f"{_f(e['scr_amplitude_median_uS'], '.3f')} µS); tonic level median {e['tonic_median_uS']:.2f} µS. "
            "Conductance levels differ widely between people: compare a person with themselves.",
        ]
    return lines


def _workload_lines(res: PhysiologyResult) -> list[str]:
    """Return the report's lines on the relative heart rate and the cardiovascular load."""
    cvl = res.hrv_whole.get("cardiovascular_load_pct")
    if cvl is None:
        why = "no maximal heart rate was given (`--hr-max BPM` or `--age YEARS`)"
        if not np.isfinite(res.hr_rest):
            why = f"the resting heart rate is not known ({res.hr_rest_from or 'no heart rate'})"
        return ["", f"Relative heart rate (%HRR): not computed, since {why}."]
    limit = physio.CVL_LIMIT_PCT
    verdict = "above" if cvl > limit else "within"
    return [
        "",
        "### Relative heart rate and cardiovascular load",
        "",
        f"%HRR = 100 (HR - HR_rest) / (HR_max - HR_rest), the share of the heart-rate reserve in use "
        f"(`hrr_pct` in `hrv.csv`), with HR_rest {res.hr_rest:.0f} bpm ({res.hr_rest_from}) and HR_max "
        f"{res.hr_max:.0f} bpm ({res.hr_max_from}). Its mean over the recording, the cardiovascular load, is "
        f"**{_f(cvl, '.1f')} %**: {verdict} the usual limit of {limit:g} % for an eight-hour day. It says how "
        "hard the work was for this person's heart (heat, stress and posture raise it too), not why.",
    ]


def write_physiology(res: PhysiologyResult, out: Path, *, plots: bool = True) -> list[Path]:
    """``hrv.csv`` and ``eda.csv`` (the windows) and, with matplotlib, ``physiology.png``.

    Parameters
    ----------
    res : PhysiologyResult
        The physiology of a recording.
    out : Path
        The folder.
    plots : bool
        Draw the figure.

    Returns
    -------
    list of Path
        The files written.
    """
    files = [
        write_table(table, out / f"{name}.csv")
        for name, table in (("hrv", res.hrv), ("eda", res.eda))
        if table is not None
    ]
    if plots:
        fig = _figure(res, out)
        if fig is not None:
            files.append(fig)
    return files


def _figure(res: PhysiologyResult, out: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    panels = (2 if res.hrv is not None else 0) + (1 if res.eda is not None else 0)
    fig, axes = plt.subplots(panels, 1, figsize=(10, 2.4 * panels), sharex=True, squeeze=False)
    ax = list(axes[:, 0])
    # time 0 is the first sample of the streams shown (the EDA trace starts at 0, not at -0.1 min)
    starts = [t["stamp"][0] for t in (res.hrv, res.eda) if t is not None and t["stamp"].size]
    if res.eda_series is not None and res.eda_series[0].size:
        starts.append(float(res.eda_series[0][0]))
    t0 = min(starts) if starts else 0.0
    if res.hrv is not None:
        a, b = ax.pop(0), ax.pop(0)
        a.plot((res.hrv["stamp"] - t0) / 60, res.hrv["heart_rate_bpm"], color="tab:red", lw=1)
        a.set_ylabel("heart rate (bpm)")
        a.set_title(f"Heart rate, HRV and electrodermal activity ({res.window_s:g} s windows)")
        b.plot((res.hrv["stamp"] - t0) / 60, res.hrv["rmssd_ms"], color="tab:blue", lw=1)
        b.set_ylabel("RMSSD (ms)")
    if res.eda is not None and res.eda_series is not None:
        c = ax.pop(0)
        ts, v = res.eda_series
        c.plot((ts - t0) / 60, v, color="tab:green", lw=0.7, label="conductance")
        c.plot((res.eda["stamp"] - t0) / 60, res.eda["tonic_uS"], color="k", lw=1, label="tonic")
        if res.scr_onsets is not None:
            c.plot(
                (res.scr_onsets - t0) / 60,
                np.full(len(res.scr_onsets), np.nanmin(v)),
                "|",
                color="tab:green",
                label=f"SCR onsets ({len(res.scr_onsets)})",
            )
        c.set_ylabel("EDA (µS)")
        c.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel(f"minutes ({res.window_s:g} s windows)")
    fig.tight_layout()
    path = out / "physiology.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
