r"""Evaluation of an alignment against ground truth: position and heading errors, drift, latency.

Pure functions on arrays; :func:`evaluate_session` puts them together for a simulated session.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._validation import as_float_array, check_shape
from .errors import InputError
from .rotations import rotation_angle
from .transform import Transform

__all__ = [
    "aligned_positions",
    "angle_difference",
    "apply_transforms",
    "distance_from_identity",
    "evaluate_ergonomics",
    "evaluate_session",
    "heading",
    "linear_rate",
    "position_error",
    "smooth_positions",
    "summary",
]


def summary(values: Any, percentiles: tuple[float, ...] = (50, 95)) -> dict[str, float]:
    """``{"p50": ..., "p95": ..., "max": ...}`` of the finite values (NaN entries ignored; all NaN if none).

    Examples
    --------
    >>> summary([1.0, 2.0, 3.0, float("nan")])
    {'p50': 2.0, 'p95': 2.9, 'max': 3.0}
    """
    v = as_float_array(values, "values").ravel()
    v = v[np.isfinite(v)]
    keys = [f"p{p:g}" for p in percentiles] + ["max"]
    if v.size == 0:
        return dict.fromkeys(keys, math.nan)
    out = {f"p{p:g}": float(np.percentile(v, p)) for p in percentiles}
    out["max"] = float(v.max())
    return out


def position_error(estimate: Any, truth: Any) -> np.ndarray:
    """Euclidean distance between corresponding points ``(..., 3)`` (NaN where either is NaN)."""
    a, b = as_float_array(estimate, "estimate"), as_float_array(truth, "truth")
    if a.shape != b.shape or a.shape[-1] != 3:
        raise InputError(f"Expected two arrays of the same shape (..., 3), got {a.shape} and {b.shape}.")
    return np.linalg.norm(a - b, axis=-1)


def heading(left_hip: Any, right_hip: Any) -> np.ndarray:
    r"""Yaw (rad) of the body's forward direction from the hip line, in a z-up frame.

    With :math:`l = p_{left} - p_{right}` (pointing left), forward is :math:`(l_y, -l_x)`.

    Examples
    --------
    >>> float(heading([0.0, 0.1, 1.0], [0.0, -0.1, 1.0])) == 0.0   # hips along y: facing +x
    True
    """
    lh, rh = as_float_array(left_hip, "left_hip"), as_float_array(right_hip, "right_hip")
    lat = lh - rh
    return np.arctan2(-lat[..., 0], lat[..., 1])


def angle_difference(a: Any, b: Any) -> np.ndarray:
    """Smallest signed difference ``a - b`` of angles, in (-pi, pi]."""
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    return np.pi - np.mod(np.pi - d, 2 * np.pi)


def distance_from_identity(rotation: Any, translation: Any) -> tuple[np.ndarray, np.ndarray]:
    """Translation norm (m) and rotation angle (rad) of a stack of transforms ``(K, 3, 3)``, ``(K, 3)``."""
    R = check_shape(as_float_array(rotation, "rotation"), (None, 3, 3), "rotation")
    t = check_shape(as_float_array(translation, "translation"), (None, 3), "translation")
    return np.linalg.norm(t, axis=1), rotation_angle(np.broadcast_to(np.eye(3), R.shape), R)


def linear_rate(times: Any, values: Any) -> tuple[float, float]:
    """Least-squares line ``values ≈ slope * times + intercept`` over the finite samples.

    Examples
    --------
    >>> linear_rate([0, 1, 2, 3], [1.0, 3.0, 5.0, 7.0])
    (2.0, 1.0)
    """
    t, v = as_float_array(times, "times").ravel(), as_float_array(values, "values").ravel()
    if t.shape != v.shape:
        raise InputError(f"Expected times and values of the same length, got {t.shape} and {v.shape}.")
    ok = np.isfinite(t) & np.isfinite(v)
    if ok.sum() < 2:
        return math.nan, math.nan
    slope, intercept = np.polyfit(t[ok], v[ok], 1)
    return float(round(slope, 12)), float(round(intercept, 12))


def apply_transforms(rotation: np.ndarray, translation: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply per-sample transforms ``(K, 3, 3)``, ``(K, 3)`` to points ``(K, J, 3)``."""
    return np.einsum("kij,knj->kni", rotation, points) + translation[:, None, :]


def aligned_positions(
    result: Any, stamps: np.ndarray, positions: np.ndarray, T_world_reference: Transform | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Moving-stream positions ``(K, J, 3)`` at ``stamps`` mapped by the estimate in force then
    (causal: the last step at or before each stamp), and then into world by ``T_world_reference``.
    NaN before the first estimate."""
    R, t = result.transform_at(stamps)
    if T_world_reference is not None:
        Rw, tw = T_world_reference.rotation, T_world_reference.translation
        R = Rw @ R
        t = t @ Rw.T + tw
    return apply_transforms(R, t, positions), R, t


def evaluate_session(
    session: Any, result: Any, latency_us: np.ndarray | None = None, pairs_per_s: float | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Metrics of an alignment of a simulated :class:`~hdtfusion.app.sim.SimulatedSession` (``hdtfusion demo``)."""
    from .drift import estimate_drift
    from .joints import XSENS_SEGMENTS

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
    # drift: the estimated T_world_inertial vs the simulated one, both as distance from identity
    t_rel = session.inertial_stamps - session.inertial_stamps[0]
    est_tr, est_rot = distance_from_identity(R_w, t_w)
    true_tr, true_rot = distance_from_identity(session.T_world_inertial_rotation, session.T_world_inertial_translation)
    # the estimate's rates: the robust fit `hdtfusion align` prints (one bad estimate cannot move it)
    drift = estimate_drift(session.inertial_stamps, R_w, t_w)
    est_rate_t, est_rate_r = drift.translation_mm_s * 1e-3, drift.rotation_mrad_s * 1e-3
    true_rate_t = linear_rate(t_rel, true_tr)[0]
    true_rate_r = linear_rate(t_rel, true_rot)[0]
    skipped = int((result.skip_code >= 0).sum())
    metrics: dict[str, Any] = {
        "scenario": {
            "duration_s": cfg.duration_s,
            "seed": cfg.seed,
            "markerless_hz": cfg.markerless_hz,
            "inertial_hz": cfg.inertial_hz,
        },
        "frames": {
            "markerless": int(session.markerless_has_body.sum()),
            "inertial": int(session.inertial_stamps.size),
            "aligned_steps": int(len(result) - skipped),
            "skipped": skipped,
            "skipped_by_reason": result.skip_counts(),
            "simulated_flipped": int(session.markerless_flipped.sum()),
            "flagged_flipped": int(result.flipped.sum()),
            "flagged_flipped_correctly": int(
                (result.flipped & session.markerless_flipped[session.markerless_has_body]).sum()
            )
            if len(result) == int(session.markerless_has_body.sum())
            else None,
        },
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
        "drift": {
            "translation_rate_mm_s": est_rate_t * 1e3,
            "rotation_rate_mrad_s": est_rate_r * 1e3,
            "translation_max_m": float(np.nanmax(est_tr)),
            "rotation_max_rad": float(np.nanmax(est_rot)),
            "simulated_translation_rate_mm_s": true_rate_t * 1e3,
            "simulated_rotation_rate_mrad_s": true_rate_r * 1e3,
            "simulated_translation_max_m": float(true_tr.max()),
            "simulated_rotation_max_rad": float(true_rot.max()),
        },
        "timing": {
            "align_us": summary(latency_us if latency_us is not None else [], percentiles=(50, 99)),
            "pairs_per_s": float(pairs_per_s) if pairs_per_s is not None else math.nan,
        },
    }
    e, d = metrics["error_m"], metrics["drift"]

    def within(x: float, ref: float, tol: float = 0.5) -> bool:
        return bool(math.isfinite(x) and abs(x - ref) <= tol * abs(ref))

    metrics["targets"] = {
        "raw_pelvis_max_above_1m": bool(e["raw_pelvis"]["max"] > 1.0),
        "aligned_pelvis_p95_le_0.05m": bool(e["aligned_pelvis"]["p95"] <= 0.05),
        "aligned_pelvis_occluded_p95_le_0.15m": bool(e["aligned_pelvis_occluded"]["p95"] <= 0.15),
        "aligned_wrist_left_p95_le_0.08m": bool(e["aligned_wrist_left"]["p95"] <= 0.08),
        "heading_p95_le_3deg": bool(metrics["heading_error_deg"]["aligned"]["p95"] <= 3.0),
        "drift_translation_rate_within_50pct": within(d["translation_rate_mm_s"], d["simulated_translation_rate_mm_s"]),
        "drift_rotation_rate_within_50pct": within(d["rotation_rate_mrad_s"], d["simulated_rotation_rate_mrad_s"]),
    }
    series = {
        "t": t_rel,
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


def smooth_positions(positions: np.ndarray, stamps: np.ndarray, window_s: float) -> np.ndarray:
    """Centred moving average of ``(T, J, 3)`` positions over ``window_s`` seconds (NaN-aware: a
    missing value is left out of its neighbours' means and stays missing)."""
    from scipy.ndimage import uniform_filter1d

    dt = float(np.median(np.diff(stamps))) if stamps.size > 1 else 1.0
    w = max(1, round(window_s / dt))
    if w == 1:
        return positions
    ok = np.isfinite(positions)
    num = uniform_filter1d(np.where(ok, positions, 0.0), w, axis=0, mode="nearest")
    den = uniform_filter1d(ok.astype(np.float64), w, axis=0, mode="nearest")
    out = num / np.where(den > 0, den, np.nan)
    out[~ok] = np.nan
    return out


def evaluate_ergonomics(
    session: Any, series: dict[str, Any], *, smooth_s: float = 0.25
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
    from . import ergonomics as E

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
            which: {int(lvl): float(n * dt) for lvl, n in enumerate(np.bincount(s.action_level[sel])) if n and lvl}
            for which, s in (("truth", rt), ("fused", rf))
        }

    metrics = {
        "rula_agreement_fused": float(np.mean(rf.grand == rt.grand)),
        "rula_agreement_markerless": float(np.mean(rm.grand == rt.grand[near])),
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
