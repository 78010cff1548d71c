r"""The demo's evaluation against the simulator's ground truth.

The demo's evaluation: a simulated session's alignment, ergonomics and physiology against the
simulator's ground truth (``hdtfusion demo``).

These functions read the simulator's records (:class:`~hdtfusion.app.sim.SimulatedSession`,
:class:`~hdtfusion.app.sim.physiology.SimulatedPhysiology`); the measures they put together are the
library's functions on plain arrays (:mod:`hdtfusion.evaluation`,
:func:`hdtfusion.physio.evaluation.match_events`).

**Physiology.**

- **R peaks**: :func:`~hdtfusion.physio.ecg_process` on the simulated 130 Hz ECG, matched one to one
  with the true beats within 50 ms (:func:`~hdtfusion.physio.evaluation.match_events`): F1 and the
  median timing error.
- **HRV**: the strap's RR notifications fed to :class:`~hdtfusion.physio.HrvWindow` (60 s, every
  5 s) as a live session does; each window's RMSSD against the RMSSD of the true sinus intervals
  ending in the same window: :math:`e = 100\,(\mathrm{RMSSD}/\mathrm{RMSSD}^\star - 1)` %.
- **EDA**: :func:`~hdtfusion.physio.scr_peaks` on the whole conductance signal, onsets matched with
  the true ones within 1 s; :class:`~hdtfusion.physio.EdaWindow` for the SCR rate and tonic level.
- **Stress against rest**: the medians of heart rate, RMSSD and SCR rate over the windows that lie
  entirely inside a stress episode and over those that touch none.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..evaluation import (
    aligned_positions,
    angle_difference,
    distance_from_identity,
    heading,
    linear_rate,
    position_error,
    smooth_positions,
    summary,
)
from ..physio import EdaWindow, HrvWindow, ecg_process, hrv_time, scr_peaks
from ..physio.evaluation import match_events
from ..workcell import ZONE_UNKNOWN, PostureSeries, Workcell, occupancy, per_zone

if TYPE_CHECKING:
    from ..batch import SequenceAlignment
    from .sim import SimulatedSession
    from .sim.physiology import SimulatedPhysiology

__all__ = ["evaluate_ergonomics", "evaluate_physiology", "evaluate_session", "evaluate_workcell", "inertial_only"]


def evaluate_session(
    session: SimulatedSession,
    result: SequenceAlignment,
    latency_us: np.ndarray | None = None,
    pairs_per_s: float | None = None,
    config: Any = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Metrics of an alignment of a simulated :class:`~hdtfusion.app.sim.SimulatedSession` (``hdtfusion demo``).

    Parameters
    ----------
    session : SimulatedSession
        The simulated session.
    result : SequenceAlignment
        Its alignment.
    latency_us : ndarray, optional
        The streaming aligner's latency per update, µs.
    pairs_per_s : float, optional
        The batch alignment's throughput.
    config : AlignerConfig, optional
        The configuration ``result`` was aligned with (for :func:`association_metrics`).

    Returns
    -------
    metrics : dict
        The figures (``metrics.json``).
    series : dict
        The series the figures and the other evaluations use.
    """
    from ..joints import XSENS_SEGMENTS

    cfg = session.config
    seg = {name: i - 1 for i, name in XSENS_SEGMENTS.items()}
    pel, wl = seg["Pelvis"], seg["LeftHand"]  # the LeftHand segment origin is the wrist
    truth = session.truth_inertial_world
    raw = session.inertial_positions  # read as if the inertial frame were still world
    aligned, R_w, t_w = aligned_positions(result, session.inertial_stamps, raw, session.T_world_camera)
    err_raw = position_error(raw[:, pel], truth[:, pel])
    err_pel = position_error(aligned[:, pel], truth[:, pel])
    err_wrist = position_error(aligned[:, wl], truth[:, wl])
    occl = session.markerless_occluded
    # Heading error of the aligned skeleton: the yaw of R_est R_true^T, the rotation about the
    # vertical by which the aligned skeleton is turned from the truth. (The yaw of the hip line, an
    # 18 cm baseline of two noisy joints, is also reported.)
    R_err = np.matmul(R_w, session.T_world_inertial_rotation.transpose(0, 2, 1))
    head_err = np.degrees(np.abs(np.arctan2(R_err[:, 1, 0] - R_err[:, 0, 1], R_err[:, 0, 0] + R_err[:, 1, 1])))
    hl, hr = seg["LeftUpperLeg"], seg["RightUpperLeg"]
    hip_err = np.degrees(
        np.abs(angle_difference(heading(aligned[:, hl], aligned[:, hr]), heading(truth[:, hl], truth[:, hr])))
    )
    t_rel = session.inertial_stamps - session.inertial_stamps[0]
    est_tr, est_rot = distance_from_identity(R_w, t_w)
    true_tr, true_rot = distance_from_identity(session.T_world_inertial_rotation, session.T_world_inertial_translation)
    metrics: dict[str, Any] = {
        "scenario": {
            "duration_s": cfg.duration_s,
            "seed": cfg.seed,
            "markerless_hz": cfg.markerless_hz,
            "inertial_hz": cfg.inertial_hz,
        },
        "frames": _frame_counts(session, result),
        "association": association_metrics(session, result, config),
        "error_m": {
            "raw_pelvis": summary(err_raw),
            "aligned_pelvis": summary(err_pel),
            "aligned_pelvis_occluded": summary(err_pel[occl]),
            "aligned_wrist_left": summary(err_wrist),
        },
        "heading_error_deg": {
            "aligned": {k: v for k, v in summary(head_err).items() if k != "max"},
            "aligned_hip_line": {k: v for k, v in summary(hip_err).items() if k != "max"},
        },
        "drift": _drift_metrics(session, R_w, t_w, (est_tr, est_rot), (true_tr, true_rot)),
        "timing": {
            "align_us": summary(latency_us if latency_us is not None else [], percentiles=(50, 99)),
            "pairs_per_s": float(pairs_per_s) if pairs_per_s is not None else math.nan,
        },
    }
    metrics["targets"] = _alignment_targets(metrics)
    series = {
        "t": t_rel,
        "inertial_only": inertial_only(session, R_w, t_w),
        "err_raw_pelvis": err_raw,
        "err_aligned_pelvis": err_pel,
        "err_aligned_wrist": err_wrist,
        "heading_error_deg": head_err,
        "est_translation": est_tr,
        "est_rotation": est_rot,
        "true_translation": true_tr,
        "true_rotation": true_rot,
        "aligned": aligned,
        "raw": raw,
        "truth": truth,
    }
    return metrics, series


def _frame_counts(session: SimulatedSession, result: SequenceAlignment) -> dict[str, Any]:
    """Return the frames of each stream, the steps aligned and skipped, and the flips simulated and flagged."""
    skipped = int((result.skip_code >= 0).sum())
    has_body = session.markerless_has_body
    rows = session.reference_rows()
    frame = rows.frame[rows.starts]
    return {
        "markerless": int(has_body.sum()),
        "inertial": int(session.inertial_stamps.size),
        "aligned_steps": int(len(result) - skipped),
        "skipped": skipped,
        "skipped_by_reason": result.skip_counts(),
        "simulated_flipped": int(session.markerless_flipped.sum()),
        "flagged_flipped": int(result.flipped.sum()),
        "flagged_flipped_correctly": int((result.flipped & session.markerless_flipped[frame]).sum()),
    }


def association_metrics(session: SimulatedSession, result: SequenceAlignment, config: Any = None) -> dict[str, Any]:
    """Return which body each step took against the truth: the operator's, another's, none.

    Parameters
    ----------
    session : SimulatedSession
        The simulated session (with or without bystanders and co-workers), as its operator sees
        it (:meth:`~hdtfusion.app.sim.SimulatedSession.operator`).
    result : SequenceAlignment
        The alignment of that operator's suit (one step per markerless frame that holds a body).
    config : AlignerConfig, optional
        The configuration ``result`` was aligned with (default ``AlignerConfig()``).

    Returns
    -------
    dict
        ``operator_frames`` (steps whose frame holds the operator's body), ``operator_taken_share``
        (of the steps at which the operator alone in the cell is taken, the share at which this
        alignment took the operator's body too), ``wrong_body_frames`` (steps that took anyone
        else's body: the target is 0), ``bystander_frames`` (steps with a bystander in view),
        ``bystander_taken`` (steps that took a bystander's body), ``co_worker_taken`` (steps that
        took another operator's), ``bystanders_seen`` (body ids the bystanders had), and the steps
        refused as too close to tell apart and as nobody where the suit is.
    """
    import dataclasses

    from ..fit import SKIP_AMBIGUOUS, SKIP_NOT_THERE, SKIP_REASONS

    rows = session.reference_rows()
    starts = rows.starts
    taken = np.where(result.body >= 0, starts + result.body, -1)
    who = np.where(taken >= 0, rows.who[np.maximum(taken, 0)], 0)
    has = taken >= 0
    op_row = np.add.reduceat((rows.who == 0).astype(np.int64), starts) > 0 if starts.size else starts.astype(bool)
    by_row = np.add.reduceat((rows.who > 0).astype(np.int64), starts) > 0 if starts.size else starts.astype(bool)
    code = result.skip_code
    fair = op_row & (code < 0)
    if session.bystander_ids is not None or session.co_workers:  # the steps at which the operator alone is taken
        alone = dataclasses.replace(
            session, bystander_ids=None, bystander_positions=None, bystander_confidences=None, co_workers=()
        ).align(config)
        at = np.searchsorted(result.stamps, alone.stamps[alone.aligned])
        fair = np.zeros(len(result), dtype=bool)
        fair[at] = True
    ids = session.bystander_ids
    return {
        "bystanders": 0 if ids is None else int(ids.shape[1]),
        "operators": 1 + len(session.co_workers),
        "operator_frames": int(op_row.sum()),
        "operator_taken_share": float(np.mean(has[fair] & (who[fair] == 0))) if fair.any() else math.nan,
        "wrong_body_frames": int((has & (who != 0)).sum()),
        "bystander_frames": int(by_row.sum()),
        "bystander_taken": int((has & (who > 0)).sum()),
        "co_worker_taken": int((has & (who < 0)).sum()),
        "bystanders_seen": int(np.unique(ids[ids >= 0]).size) if ids is not None else 0,
        "refused_too_close": int((code == SKIP_REASONS.index(SKIP_AMBIGUOUS)).sum()),
        "refused_nobody_there": int((code == SKIP_REASONS.index(SKIP_NOT_THERE)).sum()),
    }


def _drift_metrics(
    session: SimulatedSession, R_w: np.ndarray, t_w: np.ndarray, est: tuple, true: tuple
) -> dict[str, float]:
    """Return the estimated T_world_inertial against the simulated one: rates and largest distances from identity.

    The estimate's rates are the robust fit ``hdtfusion align`` prints (one bad estimate cannot
    move it); the simulated ones a least-squares line through the distance from identity.
    """
    from ..drift import estimate_drift

    t_rel = session.inertial_stamps - session.inertial_stamps[0]
    drift = estimate_drift(session.inertial_stamps, R_w, t_w)
    (est_tr, est_rot), (true_tr, true_rot) = est, true
    return {
        "translation_rate_mm_s": drift.translation_mm_s,
        "rotation_rate_mrad_s": drift.rotation_mrad_s,
        "translation_max_m": float(np.nanmax(est_tr)),
        "rotation_max_rad": float(np.nanmax(est_rot)),
        "simulated_translation_rate_mm_s": linear_rate(t_rel, true_tr)[0] * 1e3,
        "simulated_rotation_rate_mrad_s": linear_rate(t_rel, true_rot)[0] * 1e3,
        "simulated_translation_max_m": float(true_tr.max()),
        "simulated_rotation_max_rad": float(true_rot.max()),
    }


def _alignment_targets(metrics: dict[str, Any]) -> dict[str, bool]:
    """Return the demo's alignment targets, each true or false."""
    e, d = metrics["error_m"], metrics["drift"]

    def within(x: float, ref: float, tol: float = 0.5) -> bool:
        return bool(math.isfinite(x) and abs(x - ref) <= tol * abs(ref))

    return {
        "raw_pelvis_max_above_1m": bool(e["raw_pelvis"]["max"] > 1.0),
        "aligned_pelvis_p95_le_0.05m": bool(e["aligned_pelvis"]["p95"] <= 0.05),
        "aligned_pelvis_occluded_p95_le_0.15m": bool(e["aligned_pelvis_occluded"]["p95"] <= 0.15),
        "aligned_wrist_left_p95_le_0.08m": bool(e["aligned_wrist_left"]["p95"] <= 0.08),
        "heading_p95_le_3deg": bool(metrics["heading_error_deg"]["aligned"]["p95"] <= 3.0),
        "drift_translation_rate_within_50pct": within(d["translation_rate_mm_s"], d["simulated_translation_rate_mm_s"]),
        "drift_rotation_rate_within_50pct": within(d["rotation_rate_mrad_s"], d["simulated_rotation_rate_mrad_s"]),
        **_association_targets(metrics["association"]),
    }


def _association_targets(a: dict[str, Any]) -> dict[str, bool]:
    """Return the association's targets (with bystanders or co-workers in the scenario; none without)."""
    if not a["bystanders"] and a.get("operators", 1) == 1:
        return {}
    return {
        "operator_taken_share_ge_0.999": bool(a["operator_taken_share"] >= 0.999),
        "wrong_body_frames_eq_0": bool(a["wrong_body_frames"] == 0),
        "bystander_taken_eq_0": bool(a["bystander_taken"] == 0),
    }


def inertial_only(session: SimulatedSession, R_w: np.ndarray, t_w: np.ndarray, after_s: float = 60.0) -> np.ndarray:
    """Return the inertial skeleton as a lab without continuous alignment sees it.

    Registered to world once, by the estimate in force ``after_s`` seconds into the session, and never
    again.

    Parameters
    ----------
    session : SimulatedSession
        The simulated session.
    R_w, t_w : ndarray
        The estimate in force at each inertial sample (``T_world_inertial``).
    after_s : float
        When the one registration is taken, seconds into the session.

    Returns
    -------
    ndarray, shape (T, J, 3)
        The inertial skeleton in the world, registered once.
    """
    k = int(np.searchsorted(session.inertial_stamps, session.inertial_stamps[0] + after_s))
    ok = np.flatnonzero(np.isfinite(t_w[:, 0]))
    k = int(ok[np.searchsorted(ok, min(k, ok[-1]))]) if ok.size else 0
    P = session.inertial_positions
    return P @ R_w[k].T + t_w[k]


def evaluate_ergonomics(
    session: SimulatedSession, series: dict[str, Any], *, smooth_s: float = 0.25
) -> tuple[dict[str, Any], dict[str, Any]]:
    r"""Ergonomic scores of a simulated session against its ground truth (``hdtfusion demo``).

    Three skeletons are scored with :func:`hdtfusion.ergonomics.rula` and
    :func:`~hdtfusion.ergonomics.reba` (no load, defaults for what positions cannot give): the
    ground truth (the body model's inertial joints in world, without noise), the fused one (the
    inertial skeleton mapped to world by the estimate in force at each sample, ``series["aligned"]``)
    and the markerless one alone (the camera's joints mapped to world by the camera calibration, as
    the tracker gave them: joints missing in occlusions, labels swapped in flips). The markerless
    scores are compared with the truth at the nearest inertial sample. The fused and markerless
    positions are first smoothed over ``smooth_s`` seconds (:func:`smooth_positions`), as a live
    system would filter them (the markerless joints carry 2 cm of noise). The fused figure without
    smoothing is reported too (``*_unsmoothed``).

    Agreement is the share of frames whose score equals the truth's,

    .. math:: a = \frac{1}{K} \sum_k [\,s_k = s^\star_k\,],

    counting a frame that cannot be scored (score 0: before the first estimate, no body, a needed
    joint missing) as a disagreement.

    Parameters
    ----------
    session : SimulatedSession
        The simulated session.
    series : dict
        :func:`evaluate_session`'s series (the aligned positions among them).
    smooth_s : float
        As above.

    Returns
    -------
    metrics : dict
        ``rula_agreement_fused``, ``rula_agreement_markerless``, ``reba_agreement_fused``,
        ``reba_agreement_markerless``, ``trunk_flexion_error_p95_deg`` (fused against truth) and
        ``trunk_flexion_error_p95_deg_markerless``, time in each RULA action level per station
        (``rula_levels_by_activity``: seconds in each level 1-4, from the truth and from the fused
        skeleton; walking, stations 1-4, the tag).
    series : dict
        Per-inertial-sample arrays: ``rula_truth``, ``rula_fused``, ``reba_truth``, ``reba_fused``,
        and ``<angle>_truth``, ``<angle>_fused`` for ``trunk_flexion``, ``neck_flexion``,
        ``upper_arm_flexion_right`` and ``upper_arm_abduction_right``.
    """
    from .. import ergonomics as E

    truth_a = E.joint_angles(series["truth"], "xsens")
    raw_a = E.joint_angles(series["aligned"], "xsens")
    fused_a = E.joint_angles(smooth_positions(series["aligned"], session.inertial_stamps, smooth_s), "xsens")
    rt, rf = E.rula(truth_a, stamps=session.inertial_stamps), E.rula(fused_a, stamps=session.inertial_stamps)
    bt, bf = E.reba(truth_a, stamps=session.inertial_stamps), E.reba(fused_a, stamps=session.inertial_stamps)
    cam = session.T_world_camera
    M = session.markerless_stamps.size
    ml_world = cam.apply(session.markerless_positions.reshape(-1, 3)).reshape(M, -1, 3)
    ml_world = smooth_positions(ml_world, session.markerless_stamps, smooth_s)
    ml_a = E.joint_angles(ml_world, "kinect")
    rm, bm = E.rula(ml_a, stamps=session.markerless_stamps), E.reba(ml_a, stamps=session.markerless_stamps)
    io_a = E.joint_angles(smooth_positions(series["inertial_only"], session.inertial_stamps, smooth_s), "xsens")
    ri = E.rula(io_a, stamps=session.inertial_stamps)
    si = session.inertial_stamps
    near = np.clip(np.searchsorted(si, session.markerless_stamps), 1, si.size - 1)
    near -= (session.markerless_stamps - si[near - 1]) < (si[near] - session.markerless_stamps)
    tf_err = np.abs(fused_a.trunk_flexion - truth_a.trunk_flexion)
    tf_err_m = np.abs(ml_a.trunk_flexion - truth_a.trunk_flexion[near])
    dt = 1.0 / float(session.config.inertial_hz)
    by_activity: dict[str, dict[str, dict[int, float]]] = {}
    for code, name in session.ACTIVITIES.items():
        sel = session.activity == code
        if not sel.any():
            continue
        by_activity[name] = {
            which: {
                int(lvl): float(n * dt) for lvl, n in enumerate(np.bincount(s.action_level[sel].clip(0))) if n and lvl
            }
            for which, s in (("truth", rt), ("fused", rf))
        }

    metrics = {
        "rula_agreement_fused": float(np.mean(rf.grand == rt.grand)),
        "rula_agreement_markerless": float(np.mean(rm.grand == rt.grand[near])),
        "rula_agreement_inertial_only": float(np.mean(ri.grand == rt.grand)),
        "rula_disagreement_markerless_no_body": float(np.mean(~session.markerless_has_body)),
        "rula_agreement_markerless_with_body": float(
            np.mean((rm.grand == rt.grand[near])[session.markerless_has_body])
        ),
        "reba_agreement_fused": float(np.mean(bf.final == bt.final)),
        "rula_agreement_fused_unsmoothed": float(
            np.mean(E.rula(raw_a, stamps=session.inertial_stamps).grand == rt.grand)
        ),
        "smooth_s": float(smooth_s),
        "reba_agreement_markerless": float(np.mean(bm.final == bt.final[near])),
        "trunk_flexion_error_p95_deg": summary(tf_err, (95,))["p95"],
        "trunk_flexion_error_p95_deg_markerless": summary(tf_err_m, (95,))["p95"],
        "markerless_unscored_share": float(np.mean(rm.grand == 0)),
        "rula_levels_by_activity": by_activity,
    }
    out = {
        "scored_truth": PostureSeries(session.inertial_stamps, truth_a, rt, bt),
        "scored_fused": PostureSeries(session.inertial_stamps, fused_a, rf, bf),
        "rula_truth": rt.grand,
        "rula_fused": rf.grand,
        "reba_truth": bt.final,
        "reba_fused": bf.final,
        "trunk_flexion_truth": truth_a.trunk_flexion,
        "trunk_flexion_fused": fused_a.trunk_flexion,
        "neck_flexion_truth": truth_a.neck_flexion,
        "neck_flexion_fused": fused_a.neck_flexion,
        "upper_arm_flexion_right_truth": truth_a.upper_arm_flexion_right,
        "upper_arm_flexion_right_fused": fused_a.upper_arm_flexion_right,
        "upper_arm_abduction_right_truth": truth_a.upper_arm_abduction_right,
        "upper_arm_abduction_right_fused": fused_a.upper_arm_abduction_right,
    }
    return metrics, out


def _median(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else float("nan")


def evaluate_physiology(
    physiology: SimulatedPhysiology, window_s: float = 60.0, step_s: float = 5.0
) -> tuple[dict, dict]:
    """Score the indicators of a :class:`~hdtfusion.app.sim.physiology.SimulatedPhysiology`.

    Parameters
    ----------
    physiology : SimulatedPhysiology
        The simulated worker's physiology and its truth.
    window_s, step_s : float
        The HRV and EDA windows and their step, seconds.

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
    ecg = ecg_process(ph.ecg_uV, ph.ecg_hz)  # the pipeline wellbeing runs on an ECG
    peaks = ecg.peaks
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
        "ecg_quality_good_share": ecg.quality.share_good(),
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


def evaluate_workcell(
    session: SimulatedSession, series: dict[str, Any], workcell: Workcell, *, dwell_s: float = 0.5
) -> tuple[dict[str, Any], dict[str, Any]]:
    r"""Where the worker was, from each skeleton, against the truth (``hdtfusion demo``).

    The true zone per inertial sample is :func:`~hdtfusion.workcell.occupancy` of the true
    skeleton; the same rule is applied to the fused skeleton (``series["aligned"]``), to the
    inertial skeleton registered once after the first minute (``series["inertial_only"]``) and to
    the markerless skeleton alone (mapped to world by the camera calibration; compared at the
    nearest inertial sample, a frame without a body counting as wrong). Accuracy is the share of
    frames whose zone equals the true one. Per station, the share of time in RULA action level 3-4
    is compared between the fused zones with the fused scores and the true zones with the true
    scores (``series["scored_truth"]``, ``series["scored_fused"]`` from :func:`evaluate_ergonomics`).

    Parameters
    ----------
    session : SimulatedSession
        The simulated session.
    series : dict
        :func:`evaluate_session`'s series.
    workcell : Workcell
        The zones, in world coordinates.
    dwell_s : float
        The zone tracker's dwell.

    Returns
    -------
    metrics : dict
        ``station_accuracy_fused``, ``station_accuracy_inertial_only``,
        ``station_accuracy_markerless``, ``markerless_no_body_share``, per station
        ``rula_high_share`` (truth, fused), ``rula_high_share_error_max_pp``, ``visits``,
        ``intrusions`` (true, fused).
    series : dict
        ``occupancy_truth``, ``occupancy_fused``, ``occupancy_inertial_only``, ``zones_fused`` (the
        :func:`~hdtfusion.workcell.per_zone` table).
    """
    si = session.inertial_stamps
    occ = {
        name: occupancy(P, si, workcell, system="xsens", dwell_s=dwell_s)
        for name, P in (
            ("truth", session.truth_inertial_world),
            ("fused", series["aligned"]),
            ("inertial_only", series["inertial_only"]),
        )
    }
    M = session.markerless_stamps.size
    ml_world = session.T_world_camera.apply(session.markerless_positions.reshape(-1, 3)).reshape(M, -1, 3)
    occ_ml = occupancy(ml_world, session.markerless_stamps, workcell, system="kinect", dwell_s=dwell_s)
    truth = occ["truth"].zone
    truth_at_ml = occ["truth"].zone_at(session.markerless_stamps)
    ml_right = (occ_ml.zone == truth_at_ml) & session.markerless_has_body & (occ_ml.zone != ZONE_UNKNOWN)
    table_t = per_zone(occ["truth"], ergonomics=series["scored_truth"])
    table_f = per_zone(occ["fused"], ergonomics=series["scored_fused"])
    stations = [i for i, z in enumerate(workcell.zones) if z.kind == "station"]
    high = {
        workcell.zones[i].name: {
            "truth": float(table_t["rula_high_share"][i]),
            "fused": float(table_f["rula_high_share"][i]),
        }
        for i in stations
    }
    err = [100.0 * abs(v["fused"] - v["truth"]) for v in high.values() if math.isfinite(v["truth"])]
    metrics = {
        "zones": [z.name for z in workcell.zones],
        "dwell_s": float(dwell_s),
        "station_accuracy_fused": float(np.mean(occ["fused"].zone == truth)),
        "station_accuracy_inertial_only": float(np.mean(occ["inertial_only"].zone == truth)),
        "station_accuracy_markerless": float(np.mean(ml_right)),
        "markerless_no_body_share": float(np.mean(~session.markerless_has_body)),
        "rula_high_share": high,
        "rula_high_share_error_max_pp": float(max(err)) if err else math.nan,
        "visits": {"truth": len(occ["truth"].visits), "fused": len(occ["fused"].visits)},
        "intrusions": {"truth": len(occ["truth"].intrusions), "fused": len(occ["fused"].intrusions)},
    }
    out = {f"occupancy_{k}": v for k, v in occ.items()} | {"zones_fused": table_f}
    return metrics, out


def camera_metrics(session: SimulatedSession, one: SequenceAlignment, config: Any = None) -> dict[str, Any]:
    """Return one camera against two: the second calibrated from the session, both feeding one estimate.

    The second tracker is placed as a lab would place it: :func:`hdtfusion.calibration.static_transform`
    on the first 60 s both saw, on the joints both measured (confidence 2 or more; its error against
    the truth is reported). Its frames, mapped into the
    first tracker's frame, join the first one's in stamp order, and one alignment takes both.

    Parameters
    ----------
    session : SimulatedSession
        A session with ``cameras=2``.
    one : SequenceAlignment
        Its alignment with the first camera alone.
    config : AlignerConfig, optional
        The aligner's configuration.

    Returns
    -------
    dict
        ``calibration`` (the error of the second tracker's transform: ``error_mm``, ``error_deg``)
        and, for ``one`` and ``two`` cameras: ``fresh_fit_share`` (the share of inertial samples
        with an aligned step in the 0.5 s before), ``aligned_pelvis_p95_m`` and
        ``aligned_pelvis_occluded_p95_m`` (while the first camera does not see the pelvis).
    """
    from ..batch import align_sequence
    from ..calibration import static_transform
    from ..joints import XSENS_SEGMENTS
    from ..rotations import rotation_angle
    from ..skeleton import Skeleton

    assert session.second_camera_positions is not None and session.second_camera_stamps is not None
    assert session.T_world_camera2 is not None
    rows = session.reference_rows()
    pos2, st2 = session.second_camera_positions, session.second_camera_stamps
    early = np.flatnonzero(st2 < st2[0] + 60.0)
    ids = session.markerless_ids
    conf2 = np.broadcast_to(session.markerless_confidences.max(axis=0), (st2.size, 32))

    def frames(stamps, positions, confidences, k):
        return [Skeleton(ids, positions[i], float(stamps[i]), "cam", confidences[i], system="kinect") for i in k]

    first = np.flatnonzero(rows.stamps < rows.stamps[0] + 60.0)
    cal = static_transform(
        frames(rows.stamps, rows.positions, rows.confidences, first), frames(st2, pos2, conf2, early), min_confidence=2
    )
    truth = session.T_world_camera.inverse() @ session.T_world_camera2
    mapped = cal.transform.apply(pos2.reshape(-1, 3)).reshape(pos2.shape)
    stamps = np.concatenate([rows.stamps, st2])
    order = np.argsort(stamps, kind="stable")
    two = align_sequence(
        np.concatenate([rows.positions, mapped])[order], session.inertial_positions, config,
        reference_stamps=stamps[order], moving_stamps=session.inertial_stamps,
        reference_confidences=np.concatenate([rows.confidences, conf2])[order],
    )  # fmt: skip
    pel = next(i - 1 for i, name in XSENS_SEGMENTS.items() if name == "Pelvis")
    out: dict[str, Any] = {
        "calibration": {
            "error_mm": float(1000 * np.linalg.norm(cal.transform.translation - truth.translation)),
            "error_deg": float(np.degrees(rotation_angle(cal.transform.rotation, truth.rotation))),
        }
    }
    for name, res in (("one", one), ("two", two)):
        aligned, _, _ = aligned_positions(
            res, session.inertial_stamps, session.inertial_positions, session.T_world_camera
        )
        err = position_error(aligned[:, pel], session.truth_inertial_world[:, pel])
        fits = res.stamps[res.aligned]
        k = np.searchsorted(fits, session.inertial_stamps, side="right") - 1
        age = session.inertial_stamps - fits[np.maximum(k, 0)]
        out[name] = {
            "fresh_fit_share": float(np.mean((k >= 0) & (age <= 0.5))),
            "aligned_pelvis_p95_m": summary(err)["p95"],
            "aligned_pelvis_occluded_p95_m": summary(err[session.markerless_occluded])["p95"],
        }
    return out
