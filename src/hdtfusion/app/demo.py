"""The demo job: simulate the lab session, align it, evaluate it, and write the report.

``hdtfusion demo`` calls :func:`run_demo`; it can also be used from Python.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..batch import SequenceAlignment
from ..config import AlignerConfig
from ..progress import Progress, stage
from ..workcell import Workcell
from .evaluation import camera_metrics, evaluate_ergonomics, evaluate_physiology, evaluate_session, evaluate_workcell
from .sim import ScenarioConfig, SimulatedSession, demo_workcell, simulate

__all__ = ["DemoRun", "demo_aligner_config", "measure_latency", "run_demo"]


@dataclass
class DemoRun:
    """What :func:`run_demo` produced."""

    metrics: dict
    session: SimulatedSession
    result: SequenceAlignment
    out: Path


def demo_aligner_config() -> AlignerConfig:
    """Return the demo's aligner: :meth:`AlignerConfig.lab_default` with joints of LOW confidence dropped.

    Returns
    -------
    AlignerConfig
        The configuration.
    """
    return AlignerConfig.lab_default().replace(min_confidence=2)


def measure_latency(session, config: AlignerConfig, seconds: float = 300.0, progress: bool = True) -> np.ndarray:
    """Measure the streaming aligner's latency per update.

    Stream the first ``seconds`` of the session through :class:`~hdtfusion.SkeletonAligner` (merged
    by stamp, as they would arrive) and time each call that completes a step, in microseconds.

    Parameters
    ----------
    session : SimulatedSession
        The session.
    config : AlignerConfig
        The aligner's configuration.
    seconds : float
        How much of the session to stream.
    progress : bool
        Show a progress line.

    Returns
    -------
    ndarray
        Microseconds per update.
    """
    from ..aligner import SkeletonAligner

    events: list = []  # (is_reference, what to push): the bodies of one stamp together
    for _, is_reference, skel in session.events(until=session.inertial_stamps[0] + seconds):
        if is_reference and events and events[-1][0] and events[-1][1][0].stamp == skel.stamp:
            events[-1][1].append(skel)
        else:
            events.append((is_reference, [skel] if is_reference else skel))
    aligner = SkeletonAligner(config)
    clock = time.perf_counter_ns
    out = []
    with Progress(len(events), "measuring streaming latency", enabled=progress) as bar:
        for i, (is_reference, item) in enumerate(events):
            push = aligner.push_reference if is_reference else aligner.push_moving
            t0 = clock()
            step = push(item)
            dt = clock() - t0
            if step is not None:
                out.append(dt / 1e3)
            if i % 2000 == 0:
                bar.update(2000)
    return np.array(out)


def run_demo(
    scenario: ScenarioConfig | None = None,
    config: AlignerConfig | None = None,
    out: str | Path = "hdtfusion-demo",
    *,
    plots: bool = True,
    progress: bool = True,
    workcell: Workcell | None = None,
) -> DemoRun:
    """Simulate, align, evaluate; write ``metrics.json``, ``report.md`` and the figures into ``out``.

    ``workcell`` (in world coordinates, z up) replaces the simulated line's own
    (:func:`~hdtfusion.app.sim.demo_workcell`).

    Returns a :class:`DemoRun` with the metrics (the content of ``metrics.json``), the simulated
    session and the alignment.

    Parameters
    ----------
    scenario : ScenarioConfig, optional
        The simulated session (the default one).
    config : AlignerConfig, optional
        The aligner's configuration (the demo's).
    out : str or os.PathLike
        The output folder.
    plots : bool
        Draw the figures.
    progress : bool
        Show progress lines.
    workcell : Workcell, optional
        As above.

    Returns
    -------
    DemoRun
        As above.
    """
    from .report import write_figures, write_metrics, write_report

    t_start = time.perf_counter()
    scenario = scenario or ScenarioConfig()
    config = config or demo_aligner_config()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with stage(f"simulating {scenario.duration_s:.0f} s (seed {scenario.seed})", enabled=progress):
        session = simulate(scenario)
    hb = session.markerless_has_body
    n_ops = 1 + len(session.co_workers)
    what = f"{int(hb.sum()):,} markerless" if n_ops == 1 else f"every body of {n_ops} operators' camera frames"
    with stage(f"aligning {what} with {session.inertial_stamps.size:,} inertial frames", enabled=progress):
        t0 = time.perf_counter()
        results = [session.align(config)] if n_ops == 1 else session.align_cell(config)
        pairs_per_s = sum(len(r) for r in results) / (time.perf_counter() - t0)
    result = results[0]
    latency = measure_latency(session, config, seconds=min(60.0, scenario.duration_s), progress=progress)
    cell = workcell or demo_workcell()
    metrics, series = _evaluate_operator(session, result, latency, pairs_per_s, config, cell, progress)
    if session.second_camera_positions is not None:
        with stage("a second camera: calibrated from the session, aligned with the first", enabled=progress):
            metrics["cameras"] = camera_metrics(session, result, config)
    if n_ops > 1:
        metrics["operators"] = [_operator_summary(1, metrics)]
        for k in range(1, n_ops):
            with stage(f"operator {k + 1}: the same evaluation", enabled=progress):
                mk, _ = _evaluate_operator(
                    session.operator(k), results[k], latency, pairs_per_s, config, cell, progress=False
                )
            metrics["operators"].append(_operator_summary(k + 1, mk))
            metrics["targets"].update({f"operator {k + 1}: {key}": ok for key, ok in mk["targets"].items()})
    figures = []
    if plots:
        with stage("drawing figures", enabled=progress):
            figures = write_figures(session, series, metrics, latency, out)
    total = time.perf_counter() - t_start
    metrics["timing"]["total_s"] = total
    if scenario.duration_s >= ScenarioConfig.duration_s and n_ops == 1:  # the 60 s target: the default run
        metrics["targets"]["runtime_le_60s"] = bool(total <= 60.0)
    cfg_text = (
        f"weight {config.weight}, max_rotation {config.max_rotation:.4f} rad, pairing {config.pairing}, "
        f"min_confidence {config.min_confidence}, flip detection {'on' if config.detect_flips else 'off'}"
    )
    write_metrics(metrics, out / "metrics.json")
    write_report(metrics, figures, out, cfg_text)
    return DemoRun(metrics, session, result, out)


def _evaluate_operator(
    session: SimulatedSession, result: SequenceAlignment, latency: np.ndarray, pairs_per_s: float,
    config: AlignerConfig, cell: Workcell, progress: bool,
) -> tuple[dict, dict]:  # fmt: skip
    """Return one operator's metrics and series: alignment, ergonomics, workcell, physiology, targets."""
    with stage("evaluating against ground truth", enabled=progress):
        metrics, series = evaluate_session(session, result, latency, pairs_per_s, config)
    with stage("scoring ergonomics (RULA, REBA) against ground truth", enabled=progress):
        ergo, ergo_series = evaluate_ergonomics(session, series)
        series.update(ergo_series)
        metrics["ergonomics"] = ergo
        metrics["targets"].update(_ergonomics_targets(ergo))
    with stage("locating the worker in the workcell's zones", enabled=progress):
        wc, wc_series = evaluate_workcell(session, series, cell)
        series.update(wc_series)
        series["workcell"] = cell
        metrics["workcell"] = wc
        metrics["targets"].update(_workcell_targets(wc))
    if session.physiology is not None:
        with stage("physiology: R peaks, HRV and SCRs against ground truth", enabled=progress):
            phys, phys_series = evaluate_physiology(session.physiology)
            series["physiology"] = phys_series
            metrics["physiology"] = phys
            metrics["targets"].update(_physiology_targets(phys))
    return metrics, series


def _operator_summary(number: int, m: dict) -> dict:
    """Return one operator's headline figures for ``metrics.json`` section ``operators``."""
    out = {
        "operator": number,
        "association": m["association"],
        "aligned_pelvis_p95_m": m["error_m"]["aligned_pelvis"]["p95"],
        "aligned_pelvis_occluded_p95_m": m["error_m"]["aligned_pelvis_occluded"]["p95"],
        "station_accuracy_fused": m["workcell"]["station_accuracy_fused"],
        "rula_agreement_fused": m["ergonomics"]["rula_agreement_fused"],
        "targets_met": sum(bool(v) for v in m["targets"].values()),
        "targets": len(m["targets"]),
    }
    if "physiology" in m:
        out["r_peak_f1"] = m["physiology"]["r_peak_f1"]
        out["rmssd_error_pct"] = m["physiology"]["rmssd_error_pct"]
    return out


def _ergonomics_targets(ergo: dict) -> dict[str, bool]:
    return {
        "rula_agreement_fused_ge_0.95": bool(ergo["rula_agreement_fused"] >= 0.95),
        "rula_agreement_markerless_lower": bool(ergo["rula_agreement_markerless"] < ergo["rula_agreement_fused"]),
        "trunk_flexion_error_p95_le_5deg": bool(ergo["trunk_flexion_error_p95_deg"] <= 5.0),
    }


def _workcell_targets(wc: dict) -> dict[str, bool]:
    baselines = max(wc["station_accuracy_inertial_only"], wc["station_accuracy_markerless"])
    return {
        "station_accuracy_fused_ge_0.99": bool(wc["station_accuracy_fused"] >= 0.99),
        "station_accuracy_fused_beats_baselines": bool(wc["station_accuracy_fused"] > baselines),
        "station_rula_high_share_within_2pp": bool(wc["rula_high_share_error_max_pp"] <= 2.0),
    }


def _physiology_targets(phys: dict) -> dict[str, bool]:
    out = {
        "r_peak_f1_ge_0.995": bool(phys["r_peak_f1"] >= 0.995),
        "rmssd_error_within_5pct": bool(abs(phys["rmssd_error_pct"]) <= 5.0),
        "scr_f1_ge_0.9": bool(phys["scr_f1"] >= 0.9),
    }
    st, rest = phys["stress"], phys["rest"]
    if all(np.isfinite(list(st.values()))) and all(np.isfinite(list(rest.values()))):  # both seen
        out["stress_raises_hr_and_scr_lowers_rmssd"] = bool(
            st["heart_rate_bpm"] > rest["heart_rate_bpm"]
            and st["rmssd_ms"] < rest["rmssd_ms"]
            and st["scr_rate_per_min"] > rest["scr_rate_per_min"]
        )
    return out
