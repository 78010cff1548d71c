"""Figures and the Markdown report of a demo run (matplotlib, Agg backend, PNG).

matplotlib is an optional dependency (extra ``plots``); it is imported when a figure is drawn.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import require
from .wellbeing import RULA_BANDS, RULA_LEVELS

__all__ = ["write_figures", "write_metrics", "write_report"]


def _plt():
    mpl = require("matplotlib", "plots", "the demo's figures")
    mpl.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _every(n: int, target: int) -> int:
    return max(1, n // target)


def figure_path(session, series, out: Path) -> Path:
    """Xy path of the skeleton centroid, opacity growing with time: truth, raw inertial, aligned."""
    plt = _plt()
    from .sim.scenario import CAMERA, STATIONS

    fig, ax = plt.subplots(figsize=(8, 6.5))
    k = _every(series["t"].size, 4000)
    alpha = np.linspace(0.04, 1.0, series["t"][::k].size)
    for key, color, label in (
        ("raw", "tab:red", "raw inertial"),
        ("aligned", "tab:blue", "aligned inertial"),
        ("truth", "black", "ground truth"),
    ):
        pts = series[key][::k]
        c = pts.mean(axis=1)  # NaN before the first estimate: not drawn
        rgba = np.zeros((c.shape[0], 4))
        rgba[:, :3] = plt.matplotlib.colors.to_rgb(color)
        rgba[:, 3] = alpha
        ax.scatter(c[:, 0], c[:, 1], s=6 if key == "aligned" else 2, c=rgba, label=label, linewidths=0)
    for i, ((x, y), _, _) in enumerate(STATIONS):
        ax.plot(x, y, "s", color="tab:green", ms=9)
        ax.annotate(f"S{i + 1}", (x, y), textcoords="offset points", xytext=(6, 6))
    ax.plot(*session.tag_position[:2], "*", color="tab:orange", ms=12, label="tag")
    ax.plot(*CAMERA[0][:2], "^", color="tab:purple", ms=10, label="camera")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Skeleton centroid in world (opacity grows with time)")
    ax.set_aspect("equal", adjustable="datalim")
    leg = ax.legend(loc="best")
    for h in leg.legend_handles[:3]:  # the scatter entries: opaque and readable
        h.set_alpha(1.0)
        h.set_sizes([30])
    ax.grid(alpha=0.3)
    return _save(plt, fig, out / "path.png")


def figure_wrist_tag(session, series, out: Path) -> Path:
    """Left-wrist-to-tag distance over time: markerless, raw inertial, aligned; with a detail view."""
    plt = _plt()
    t = series["t"]
    tag = session.tag_position
    d_raw = np.linalg.norm(series["raw"][:, 14] - tag, axis=1)
    d_al = np.linalg.norm(series["aligned"][:, 14] - tag, axis=1)
    d_true = np.linalg.norm(series["truth"][:, 14] - tag, axis=1)
    cam = session.T_world_camera.apply(session.markerless_positions[:, 7])
    tm = session.markerless_stamps - session.inertial_stamps[0]
    d_mk = np.linalg.norm(cam - tag, axis=1)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 7))
    k = _every(t.size, 20000)
    km = _every(tm.size, 20000)
    a1.plot(tm[::km], d_mk[::km], ".", ms=1, color="tab:green", label="markerless")
    a1.plot(t[::k], d_raw[::k], color="tab:red", lw=0.8, label="raw inertial")
    a1.plot(t[::k], d_al[::k], color="tab:blue", lw=0.8, label="aligned inertial")
    a1.set_yscale("log")
    a1.set_ylabel("left wrist to tag (m)")
    a1.set_title("Left wrist to tag distance")
    a1.set_xlabel("time (s)")
    a1.legend(
        loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0
    )  # beside the panel, never over the data
    a1.grid(alpha=0.3, which="both")
    touches = np.flatnonzero(np.diff((session.activity == 5).astype(int)) == 1)
    centre = t[touches[min(2, touches.size - 1)]] + 1.5 if touches.size else t[t.size // 2]
    win = (t > centre - 8) & (t < centre + 8)
    winm = (tm > centre - 8) & (tm < centre + 8)
    a2.plot(tm[winm], d_mk[winm], ".", ms=4, color="tab:green", label="markerless")
    a2.plot(t[win], d_raw[win], color="tab:red", label="raw inertial")
    a2.plot(t[win], d_al[win], color="tab:blue", label="aligned inertial")
    a2.plot(t[win], d_true[win], "--", color="black", lw=0.8, label="ground truth")
    a2.set_ylim(0, 1.0)
    a2.set_xlabel("time (s)")
    a2.set_ylabel("distance (m)")
    a2.set_title(f"Detail: a touch of the tag at t = {centre:.0f} s")
    a2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    a2.grid(alpha=0.3, which="both")
    return _save(plt, fig, out / "wrist_tag.png")


def figure_drift(series, metrics, out: Path) -> Path:
    """Distance of the estimated transform from identity over time, with a linear fit."""
    plt = _plt()
    t = series["t"]
    k = _every(t.size, 5000)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    d = metrics["drift"]
    for ax, key, true_key, rate, unit, ylabel in (
        (axes[0], "est_translation", "true_translation", d["translation_rate_mm_s"], "mm/s", "translation (m)"),
        (axes[1], "est_rotation", "true_rotation", d["rotation_rate_mrad_s"], "mrad/s", "rotation (rad)"),
    ):
        y = series[key]
        ax.plot(t[::k], y[::k], color="tab:blue", lw=1, label="estimated")
        ax.plot(t[::k], series[true_key][::k], "--", color="black", lw=0.8, label="simulated")
        ok = np.isfinite(y)
        if ok.sum() > 2:
            slope, icpt = np.polyfit(t[ok], y[ok], 1)
            ax.plot(
                t[[0, -1]],
                icpt + slope * t[[0, -1]],
                color="tab:orange",
                lw=1.2,
                label=f"linear fit: {rate:.3f} {unit}",
            )
        ax.set_ylabel(ylabel)
        ax.legend(loc="upper left")
        ax.grid(alpha=0.3)
    axes[0].set_title("Drift of the inertial frame: distance of the estimated world ← inertial from identity")
    axes[1].set_xlabel("time (s)")
    return _save(plt, fig, out / "drift.png")


def figure_latency(latency_us: np.ndarray, out: Path) -> Path:
    """Histogram of the per-update latency, log count axis."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    v = latency_us[np.isfinite(latency_us)]
    if v.size:
        hi = np.percentile(v, 99.9) * 1.5
        ax.hist(np.minimum(v, hi), bins=120, color="tab:blue")
        ax.axvline(np.median(v), color="tab:orange", label=f"median {np.median(v):.1f} µs")
        ax.axvline(np.percentile(v, 99), color="tab:red", ls="--", label=f"p99 {np.percentile(v, 99):.1f} µs")
        ax.legend()
    ax.set_yscale("log")
    ax.set_xlabel("latency of one alignment update (µs)")
    ax.set_ylabel("count")
    ax.set_title("Per-update latency (streaming aligner, this machine)")
    ax.grid(alpha=0.3)
    return _save(plt, fig, out / "latency.png")


def figure_ergonomics(session, series, out: Path, window_s: float = 10.0) -> Path:
    """Draw the RULA grand score over time, truth and fused.

    RULA grand score over time, the worst of every ``window_s`` seconds (as a live session
    publishes it), ground truth and fused, on the action-level bands, with the activity under it.
    """
    plt = _plt()
    t = series["t"]
    win = np.floor(t / window_s).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, win[1:] != win[:-1]])
    tm = t[starts] / 60.0
    fig, ax = plt.subplots(2, 1, figsize=(10, 4.8), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    for lo, hi, color in RULA_BANDS:
        ax[0].axhspan(lo, hi, color=color, zorder=0)
    for key, color, lw, label in (
        ("rula_truth", "k", 1.4, "ground truth"),
        ("rula_fused", "tab:blue", 0.8, "fused (aligned inertial)"),
    ):
        ax[0].step(tm, np.maximum.reduceat(series[key], starts), where="post", color=color, lw=lw, label=label)
    ax[0].set_ylim(0.5, 7.5)
    ax[0].set_ylabel(f"RULA grand score\n(worst of {window_s:g} s)")
    ax[0].set_title("RULA over the session, ground truth and fused, on the action-level bands")
    from matplotlib.patches import Patch

    bands = [Patch(color=c, label=f"action level {k}") for k, (_, _, c) in enumerate(RULA_BANDS, start=1)]
    lines, _ = ax[0].get_legend_handles_labels()
    ax[0].legend(handles=[*lines, *bands], loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    ax[1].set_ylabel("activity")
    k = _every(t.size, 6000)
    ax[1].step(t[::k] / 60.0, session.activity[::k], where="post", color="tab:gray", lw=0.8)
    names = session.ACTIVITIES
    ax[1].set_yticks(list(names), [n.replace("station ", "S") for n in names.values()], fontsize=7)
    ax[1].set_xlabel("minutes")
    return _save(plt, fig, out / "ergonomics.png")


def figure_physiology(session, series, out: Path) -> Path:
    """Draw heart rate, RMSSD and skin conductance, truth and estimate.

    Heart rate and RMSSD (60 s windows every 5 s, from the strap's RR) and skin conductance
    (with its tonic level and the SCRs found), stress episodes shaded, the activity under them.
    """
    plt = _plt()
    ph, p = session.physiology, series["physiology"]
    fig, ax = plt.subplots(4, 1, figsize=(10, 7.5), sharex=True, gridspec_kw={"height_ratios": [2, 2, 2, 1]})
    ax[0].plot(
        p["hrv_t"] / 60.0, p["heart_rate_bpm"], color="tab:red", lw=1.0, label="from the strap's RR (60 s windows)"
    )
    ax[0].set_ylabel("heart rate\n(bpm)")
    ax[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    ax[0].set_title("The simulated worker's physiology, stress episodes shaded")
    ax[1].plot(p["hrv_t"] / 60.0, p["rmssd_true_ms"], color="k", lw=1.2, label="truth (sinus rhythm)")
    ax[1].plot(p["hrv_t"] / 60.0, p["rmssd_ms"], color="tab:blue", lw=0.8, label="from the strap's RR, cleaned")
    ax[1].set_ylabel("RMSSD (ms)")
    ax[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    k = _every(ph.eda_uS.size, 8000)
    t_eda = np.arange(0, ph.eda_uS.size, k) / ph.eda_hz / 60.0
    ax[2].plot(t_eda, ph.eda_uS[::k], color="tab:green", lw=0.7, label="conductance")
    ax[2].plot(p["eda_t"] / 60.0, p["tonic_uS"], color="k", lw=1.0, label="tonic (60 s window)")
    onsets = p["scr_onsets_s"]
    ax[2].plot(
        onsets / 60.0, np.full(len(onsets), np.nanmin(ph.eda_uS)), "|", color="tab:green", label="SCR onsets found"
    )
    ax[2].set_ylabel("EDA (µS)")
    ax[2].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    ax[3].set_ylabel("activity")
    ka = _every(session.activity.size, 6000)
    ta = (session.inertial_stamps[::ka] - session.inertial_stamps[0]) / 60.0
    ax[3].step(ta, session.activity[::ka], where="post", color="tab:gray", lw=0.8)
    names = session.ACTIVITIES
    ax[3].set_yticks(list(names), [n.replace("station ", "S") for n in names.values()], fontsize=7)
    ax[3].set_xlabel("minutes (stress episodes shaded)")
    for a in ax:  # the stress episodes, shaded (minutes)
        for lo, hi in ph.stress_s:
            a.axvspan(lo / 60.0, hi / 60.0, color="tab:red", alpha=0.12, lw=0)
    return _save(plt, fig, out / "physiology.png")


#: The angles of the demo's distribution figure: (series key, label, RULA band edges in degrees).
ERGONOMIC_ANGLES = (
    ("trunk_flexion", "trunk flexion", (-5, 5, 20, 60)),
    ("neck_flexion", "neck flexion", (-5, 10, 20)),
    ("upper_arm_flexion_right", "right upper arm flexion", (-20, 20, 45, 90)),
    ("upper_arm_abduction_right", "right upper arm abduction", (20,)),
)


def figure_ergonomic_angles(series, out: Path) -> Path:
    """Distributions of the angles RULA scores, truth and fused, with RULA's band edges.

    How much of the session sits near an edge, where a degree of error changes a score.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, len(ERGONOMIC_ANGLES), figsize=(12, 3.4))
    for ax, (key, label, edges) in zip(axes, ERGONOMIC_ANGLES):
        truth, fused = series[f"{key}_truth"], series[f"{key}_fused"]
        v = truth[np.isfinite(truth)]
        bins = np.linspace(np.percentile(v, 0.5) - 5, np.percentile(v, 99.5) + 5, 90) if v.size else 10
        ax.hist(v, bins=bins, histtype="step", color="k", lw=1.2, label="ground truth")
        ax.hist(fused[np.isfinite(fused)], bins=bins, histtype="step", color="tab:blue", lw=0.8, label="fused")
        for e in edges:
            ax.axvline(e, color="tab:red", ls="--", lw=0.7)
        ax.set_yscale("log")
        ax.set_xlabel(f"{label} (°)")
        ax.set_ylabel("frames")
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle("Angles RULA scores (dashed: its band edges)", fontsize=10)
    return _save(plt, fig, out / "ergonomics_angles.png")


def write_figures(session, series, metrics, latency_us, out: Path) -> list[Path]:
    """Draw the figures of the lab study (docs/validation.md) into ``out``; returns their paths.

    Parameters
    ----------
    session : SimulatedSession
        The simulated session.
    series : dict
        The evaluations' series.
    metrics : dict
        The evaluations' figures.
    latency_us : ndarray
        The streaming aligner's latency per update.
    out : Path
        The folder.

    Returns
    -------
    list of Path
        As above.
    """
    figures = [
        figure_path(session, series, out),
        figure_wrist_tag(session, series, out),
        figure_drift(series, metrics, out),
        figure_latency(latency_us, out),
    ]
    if "rula_truth" in series:
        figures.append(figure_ergonomics(session, series, out))
        figures.append(figure_ergonomic_angles(series, out))
    if "physiology" in series:
        figures.append(figure_physiology(session, series, out))
    if "occupancy_fused" in series:
        from .floorplan import figure_floor_plan
        from .sim.scenario import CAMERA

        figures.append(
            figure_floor_plan(
                series["workcell"],
                series["occupancy_fused"],
                out,
                levels=series["scored_fused"].rula.action_level,
                drifting=series["occupancy_inertial_only"],
                camera_xy=CAMERA[0][:2],
                title="Where the worker was: fused pelvis by RULA action level, and the suit alone",
            )
        )
    return figures


def jsonable(obj: Any):
    """``obj`` with numpy scalars and arrays turned into plain Python (for JSON)."""
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    return obj


def write_metrics(metrics: dict, path: Path) -> None:
    """``metrics.json`` (NaN written as null).

    Parameters
    ----------
    metrics : dict
        The figures.
    path : Path
        The JSON file.
    """
    path.write_text(json.dumps(jsonable(metrics), indent=2) + "\n")


TARGET_TEXT = {
    "raw_pelvis_max_above_1m": "raw pelvis error reaches > 1 m (realistic drift)",
    "aligned_pelvis_p95_le_0.05m": "aligned pelvis error p95 ≤ 0.05 m",
    "aligned_pelvis_occluded_p95_le_0.15m": "aligned pelvis error during occlusions p95 ≤ 0.15 m",
    "aligned_wrist_left_p95_le_0.08m": "aligned left wrist error p95 ≤ 0.08 m",
    "heading_p95_le_3deg": "heading error p95 ≤ 3°",
    "drift_translation_rate_within_50pct": "estimated translational drift rate within ±50 % of the simulated",
    "drift_rotation_rate_within_50pct": "estimated rotational drift rate within ±50 % of the simulated",
    "runtime_le_60s": "the whole command finishes in ≤ 60 s",
    "rula_agreement_fused_ge_0.95": "RULA grand score of the fused skeleton equals the truth's in ≥ 95 % of frames",
    "rula_agreement_markerless_lower": "the markerless skeleton alone agrees less often than the fused one",
    "trunk_flexion_error_p95_le_5deg": "trunk flexion of the fused skeleton within 5° of the truth (p95)",
    "r_peak_f1_ge_0.995": "R peaks of the simulated ECG found with F1 ≥ 0.995 (±50 ms)",
    "rmssd_error_within_5pct": "windowed RMSSD from the strap's RR within ±5 % of the truth (median)",
    "scr_f1_ge_0.9": "SCR onsets found with F1 ≥ 0.9 (±1 s)",
    "stress_raises_hr_and_scr_lowers_rmssd": "under stress: heart rate and SCR rate up, RMSSD down",
    "station_accuracy_fused_ge_0.99": "the fused skeleton is in the true zone in ≥ 99 % of frames",
    "station_accuracy_fused_beats_baselines": "the fused zones beat the suit registered once and the camera alone",
    "station_rula_high_share_within_2pp": "per station, the share of time in RULA 3-4 within 2 points of the truth",
}


def write_report(metrics: dict, figures: list[Path], out: Path, config_text: str) -> Path:
    """``report.md``: the numbers, the targets (met or not, said plainly) and the figures.

    Parameters
    ----------
    metrics : dict
        The figures.
    figures : list of Path
        The figures to show.
    out : Path
        The folder.
    config_text : str
        The aligner's configuration in words.

    Returns
    -------
    Path
        The report.
    """
    m = metrics
    lines = [
        "# hdtfusion demo: simulated walking-worker session",
        "",
        f"Scenario: {m['scenario']['duration_s']:.0f} s, seed {m['scenario']['seed']}, markerless "
        f"{m['scenario']['markerless_hz']:g} Hz, inertial {m['scenario']['inertial_hz']:g} Hz. Aligner: "
        f"{config_text}.",
        "",
        f"Frames: {m['frames']['markerless']:,} markerless with a body, {m['frames']['inertial']:,} inertial; "
        f"{m['frames']['aligned_steps']:,} aligned steps, {m['frames']['skipped']:,} skipped "
        f"({', '.join(f'{k}: {v:,}' for k, v in m['frames']['skipped_by_reason'].items()) or 'none'}). "
        f"The simulator flipped {m['frames']['simulated_flipped']:,} markerless frames front/back; flip detection "
        f"flagged {m['frames']['flagged_flipped']:,}, of which {m['frames']['flagged_flipped_correctly'] or 0:,} "
        "were flipped.",
        "",
        *_association_lines(m.get("association")),
        *_operator_lines(m.get("operators")),
        *_camera_lines(m.get("cameras")),
        "## Errors against ground truth",
        "",
        "| quantity | p50 | p95 | max |",
        "|---|---|---|---|",
    ]
    lines += _alignment_lines(m)
    if "ergonomics" in m:
        lines += _ergonomics_lines(m["ergonomics"])
    if "workcell" in m:
        lines += _workcell_lines(m["workcell"])
    if "physiology" in m:
        lines += _physiology_lines(m["physiology"])
    lines += _target_lines(m)
    if figures:
        lines += _figure_lines(figures)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _alignment_lines(m: dict) -> list[str]:
    """Return the alignment's errors, the drift of the inertial frame and the timing."""
    e = m["error_m"]
    lines: list[str] = []
    names = {
        "raw_pelvis": "raw inertial pelvis (m)",
        "aligned_pelvis": "aligned pelvis (m)",
        "aligned_pelvis_occluded": "aligned pelvis, markerless occluded or out (m)",
        "aligned_wrist_left": "aligned left wrist (m)",
    }
    for key, label in names.items():
        s = e[key]
        lines.append(f"| {label} | {s['p50']:.4f} | {s['p95']:.4f} | {s['max']:.4f} |")
    h = m["heading_error_deg"]
    lines.append(f"| heading of the aligned skeleton (°) | {h['aligned']['p50']:.2f} | {h['aligned']['p95']:.2f} | |")
    lines.append(
        f"| heading from the hip line (°) | {h['aligned_hip_line']['p50']:.2f} | {h['aligned_hip_line']['p95']:.2f} | |"
    )
    d = m["drift"]
    lines += [
        "",
        "## Drift of the inertial frame",
        "",
        "| | estimated | simulated |",
        "|---|---|---|",
        f"| translation rate (mm/s) | {d['translation_rate_mm_s']:.3f} | {d['simulated_translation_rate_mm_s']:.3f} |",
        f"| rotation rate (mrad/s) | {d['rotation_rate_mrad_s']:.4f} | {d['simulated_rotation_rate_mrad_s']:.4f} |",
        f"| largest translation (m) | {d['translation_max_m']:.3f} | {d['simulated_translation_max_m']:.3f} |",
        f"| largest rotation (rad) | {d['rotation_max_rad']:.3f} | {d['simulated_rotation_max_rad']:.3f} |",
        "",
        "## Timing (this machine)",
        "",
    ]
    tm = m["timing"]
    a = tm["align_us"]
    lines.append(
        f"Streaming update: median {a['p50']:.1f} µs, p99 {a['p99']:.1f} µs, max {a['max']:.1f} µs. "
        f"Batch alignment: {tm['pairs_per_s']:,.0f} frame pairs/s. Simulation, alignment, evaluation and this "
        f"report: {tm.get('total_s', math.nan):.1f} s (an MCAP or XDF file asked for is written after it)."
    )
    return lines


def _target_lines(m: dict) -> list[str]:
    """Each target, met or not, said plainly."""
    lines: list[str] = []
    lines += ["", "## Targets", ""]
    if m["scenario"]["duration_s"] < 3840 or m["scenario"]["seed"] != 0:
        lines += ["The targets are set for the default run (seed 0, 3840 s); this run is not that one.", ""]
    for key, ok in m["targets"].items():
        who, _, bare = key.rpartition(": ")
        text = TARGET_TEXT.get(bare, bare)
        lines.append(f"- {'met' if ok else '**NOT MET**'}: {f'{who}: ' if who else ''}{text}")
    missed = [k for k, ok in m["targets"].items() if not ok]
    if missed:
        lines += ["", f"**{len(missed)} target(s) not met** on this run; the numbers above are as measured."]
    return lines


def _figure_lines(figures: list[Path]) -> list[str]:
    """Return the figures with their captions."""
    lines = ["", "## Figures", ""]
    captions = {
        "path.png": "Skeleton centroid path in world: raw inertial drifts away, aligned follows the truth.",
        "wrist_tag.png": "Left wrist to tag: the aligned wrist touches the tag like the markerless one.",
        "drift.png": "The estimated drift of the inertial frame and its linear fit.",
        "latency.png": "Per-update latency of the streaming aligner.",
        "ergonomics.png": (
            "RULA grand score, the worst of every 10 s (truth and fused), on the action-level bands; the activity."
        ),
        "ergonomics_angles.png": "Distributions of the angles RULA scores, truth and fused, with its band edges.",
        "floor_plan.png": (
            "The workcell's zones and the camera; the fused pelvis coloured by RULA action level; in grey the suit "
            "registered to world once after the first minute, drifting away."
        ),
        "physiology.png": (
            "Heart rate, RMSSD (truth and estimate) and skin conductance with its tonic level and SCR onsets; "
            "stress episodes shaded; the activity."
        ),
    }
    for f in figures:
        lines += [f"![{f.stem}]({f.name})", "", captions.get(f.name, ""), ""]
    return lines


def _ergonomics_lines(g: dict) -> list[str]:
    lines = [
        "",
        "## Ergonomics",
        "",
        f"RULA and REBA per frame (no load; positions smoothed over {g['smooth_s']:g} s before scoring), "
        "compared with the ground truth's scores:",
        "",
        "| | fused (aligned inertial) | suit registered once | markerless alone |",
        "|---|---|---|---|",
        f"| RULA grand score agrees | {100 * g['rula_agreement_fused']:.1f} % | "
        f"{100 * g['rula_agreement_inertial_only']:.1f} % | {100 * g['rula_agreement_markerless']:.1f} % |",
        f"| REBA final score agrees | {100 * g['reba_agreement_fused']:.1f} % | | "
        f"{100 * g['reba_agreement_markerless']:.1f} % |",
        f"| trunk flexion error p95 (°) | {g['trunk_flexion_error_p95_deg']:.2f} | | "
        f"{g['trunk_flexion_error_p95_deg_markerless']:.2f} |",
        "",
        "Posture scores come from the suit: joint angles do not change under a rigid transform, so the suit "
        "registered once scores as well as the fused skeleton. What needs the fusion is where the posture "
        "happened (next section). "
        f"The markerless skeleton has no body in {100 * g['rula_disagreement_markerless_no_body']:.1f} % of its "
        "frames; they count as disagreements above, and over the frames with a body its RULA agrees in "
        f"{100 * g['rula_agreement_markerless_with_body']:.1f} %.",
        "",
        f"Without smoothing the fused RULA agrees in {100 * g['rula_agreement_fused_unsmoothed']:.1f} % of frames; "
        f"the markerless skeleton cannot be scored at all in "
        f"{100 * g['markerless_unscored_share']:.1f} % of its frames.",
        "",
        "Time in each RULA action level (seconds, truth / fused):",
        "",
        "| activity | " + " | ".join(RULA_LEVELS.values()) + " |",
        "|---|---|---|---|---|",
    ]
    for name, both in g["rula_levels_by_activity"].items():
        cells = [f"{both['truth'].get(lvl, 0.0):.0f} / {both['fused'].get(lvl, 0.0):.0f}" for lvl in (1, 2, 3, 4)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _workcell_lines(w: dict) -> list[str]:
    lines = [
        "",
        "## Workcell: where the worker was",
        "",
        f"The zone of the body (pelvis on the floor, {w['dwell_s']:g} s hysteresis) per inertial sample, compared "
        "with the zone of the true skeleton:",
        "",
        "| skeleton | frames in the true zone |",
        "|---|---|",
        f"| fused (aligned inertial) | {100 * w['station_accuracy_fused']:.2f} % |",
        f"| suit registered once after the first minute | {100 * w['station_accuracy_inertial_only']:.2f} % |",
        f"| markerless alone (frames without a body count as wrong: "
        f"{100 * w['markerless_no_body_share']:.1f} %) | {100 * w['station_accuracy_markerless']:.2f} % |",
        "",
        f"Visits: {w['visits']['fused']} (truth {w['visits']['truth']}); intrusions of a hand or the head into "
        f"robot zones: {w['intrusions']['fused']} (truth {w['intrusions']['truth']}).",
        "",
        "Share of time in RULA action level 3-4 per station:",
        "",
        "| station | truth | fused |",
        "|---|---|---|",
    ]
    for name, v in w["rula_high_share"].items():
        lines.append(f"| {name} | {100 * v['truth']:.1f} % | {100 * v['fused']:.1f} % |")
    return lines


def _physiology_lines(p: dict) -> list[str]:
    def f(x: float, fmt: str = ".1f") -> str:
        return "-" if x is None or not math.isfinite(x) else format(x, fmt)

    st, rest = p["stress"], p["rest"]
    return [
        "",
        "## Physiology",
        "",
        f"{p['beats']:,} simulated heartbeats ({p['ectopic_beats']} premature) and {p['scrs']} SCRs. R peaks of the "
        f"130 Hz ECG: F1 {p['r_peak_f1']:.4f}, median timing error {f(p['r_peak_timing_error_median_ms'], '.2f')} ms. "
        f"RMSSD of 60 s windows from the strap's RR (artefacts corrected) against the true sinus rhythm: median "
        f"error {f(p['rmssd_error_pct'], '+.2f')} %, |error| p95 {f(p['rmssd_error_abs_p95_pct'])} %. SCR onsets: "
        f"F1 {p['scr_f1']:.3f}; amplitude error median {f(p['scr_amplitude_error_median_pct'])} %.",
        "",
        "| 60 s windows | heart rate (bpm) | RMSSD (ms) | SCRs per minute |",
        "|---|---|---|---|",
        *(
            f"| {label} | {f(g['heart_rate_bpm'])} | {f(g['rmssd_ms'])} | {f(g['scr_rate_per_min'])} |"
            for label, g in (("inside a stress episode", st), ("at rest (no stress)", rest))
        ),
    ]


def _association_lines(a: dict | None) -> list[str]:
    """Return the report's paragraph on the bystanders (none without them)."""
    if not a or not a["bystanders"]:
        return []
    others = a.get("co_worker_taken", 0)
    return [
        f"People in view: {a['bystanders']} bystander(s) without a suit crossed the cell, in view at "
        f"{a['bystander_frames']:,} steps under {a['bystanders_seen']:,} body ids. The suit's body was taken "
        f"at {100 * a['operator_taken_share']:.2f} % of the steps it could be; a bystander's body entered a fit "
        f"at {a['bystander_taken']:,} steps, a co-worker's at {others:,}. Refused: "
        f"{a['refused_nobody_there']:,} steps with nobody where the suit is, {a['refused_too_close']:,} with "
        "bodies too close to tell apart (docs/operators.md).",
        "",
    ]


def _operator_lines(ops: list | None) -> list[str]:
    """Return the report's table of the operators of the cell (none with one operator)."""
    if not ops:
        return []
    lines = [
        f"## {len(ops)} operators, each with a suit",
        "",
        "Every suit aligned with `hf.CellAligner`: the bodies of each camera frame shared out one to one "
        "(docs/operators.md). The figures above are operator 1's; each operator's own:",
        "",
        "| operator | own body taken | wrong body in a fit | bystander taken | aligned pelvis p95 (m) "
        "| in the true zone | RULA agreement | R-peak F1 | targets met |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for o in ops:
        a = o["association"]
        f1 = f"{o['r_peak_f1']:.4f}" if "r_peak_f1" in o else "-"
        lines.append(
            f"| {o['operator']} | {100 * a['operator_taken_share']:.2f} % | {a['wrong_body_frames']:,} "
            f"| {a['bystander_taken']:,} | {o['aligned_pelvis_p95_m']:.3f} | {100 * o['station_accuracy_fused']:.2f} % "
            f"| {100 * o['rula_agreement_fused']:.1f} % | {f1} | {o['targets_met']} of {o['targets']} |"
        )
    return [*lines, ""]


def _camera_lines(c: dict | None) -> list[str]:
    """Return the report's paragraph on the second camera (none with one camera)."""
    if not c:
        return []
    one, two, cal = c["one"], c["two"], c["calibration"]
    return [
        f"Two cameras: the second placed by `calibrate cameras` on the first 60 s ({cal['error_mm']:.1f} mm, "
        f"{cal['error_deg']:.3f} deg from the truth), its fits feeding the one estimate. A fit in the last 0.5 s: "
        f"{100 * one['fresh_fit_share']:.1f} % of the time with one camera, {100 * two['fresh_fit_share']:.1f} % "
        f"with two. Aligned pelvis p95: {one['aligned_pelvis_p95_m']:.3f} m against "
        f"{two['aligned_pelvis_p95_m']:.3f} m; "
        f"while the first camera does not see it: {one['aligned_pelvis_occluded_p95_m']:.3f} m against "
        f"{two['aligned_pelvis_occluded_p95_m']:.3f} m.",
        "",
    ]
