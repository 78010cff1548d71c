r"""Ergonomics and stress per zone: what an ergonomist asks of a workcell.

:func:`per_zone` puts the per-frame scores and the physiological windows beside the occupancy:

- **time** and **visits** per zone (and a last row for the time outside every zone);
- **posture**, over the scored frames of the ergonomics series that fall in the zone (each
  frame's zone is that of the nearest occupancy frame, :meth:`Occupancy.zone_at`), each weighted
  by its duration: the share of time in RULA action level 3-4, the share in REBA risk level >= 3
  (``high``, ``very high``), the median trunk flexion and the median upper-arm elevation (the
  larger of flexion and abduction, of the more elevated arm: ISO 11226's measure);
- **physiology**, over the windows (length ``window_s``, ending at their stamp) that overlap the
  zone's visits, each weighted by its overlap :math:`w_i = \sum_v |[t_i - L, t_i] \cap [s_v, e_v]|`:
  the weighted mean heart rate, the weighted median RMSSD and the weighted mean SCR rate.

The posture scores come from the inertial suit, whose angles do not depend on the alignment; the
zones come from the fused skeleton: only the two together say which workstation the posture
belongs to.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..errors import InputError
from .occupancy import ZONE_NONE, Occupancy, frame_seconds

__all__ = ["ZONE_COLUMNS", "PostureSeries", "per_zone"]


class PostureSeries(NamedTuple):
    """Per-frame posture scores of a skeleton series, as :func:`per_zone` takes them."""

    stamps: np.ndarray
    angles: Any  # hdtfusion.ergonomics.JointAngles
    rula: Any  # hdtfusion.ergonomics.RulaScores
    reba: Any  # hdtfusion.ergonomics.RebaScores


#: The columns of the :func:`per_zone` table.
ZONE_COLUMNS = (
    "zone",
    "kind",
    "time_s",
    "visits",
    "intrusions",
    "rula_high_share",
    "reba_high_share",
    "trunk_flexion_median_deg",
    "upper_arm_elevation_median_deg",
    "heart_rate_bpm",
    "rmssd_ms",
    "scr_rate_per_min",
    "hrr_pct",
)


def per_zone(
    occupancy: Occupancy,
    *,
    ergonomics: Any = None,
    hrv: Any = None,
    eda: Any = None,
    window_s: float = 60.0,
) -> dict[str, np.ndarray]:
    """Return the indicators of each zone (see the module), one row per zone and a last row ``outside``.

    Parameters
    ----------
    occupancy : Occupancy
    ergonomics : PostureSeries or object, optional
        Per-frame scores with attributes ``stamps`` (T,), ``angles``
        (:class:`~hdtfusion.ergonomics.JointAngles`), ``rula`` and ``reba``
        (:func:`~hdtfusion.ergonomics.rula`, :func:`~hdtfusion.ergonomics.reba`).
    hrv, eda : sequence of window results, or a mapping of columns, optional
        :class:`~hdtfusion.physio.HrvWindow` results (``stamp``, ``heart_rate_bpm``, ``rmssd_ms``;
        a mapping may hold ``hrr_pct`` too, the relative heart rate, whose time-weighted mean is the
        zone's ``hrr_pct``) and :class:`~hdtfusion.physio.EdaWindow` results (``stamp``,
        ``scr_rate_per_min``), in the occupancy's time base.
    window_s : float
        The windows' length.

    Returns
    -------
    dict of str to ndarray
        The columns :data:`ZONE_COLUMNS`; NaN where a zone has nothing to measure.
    """
    if not isinstance(occupancy, Occupancy):
        raise InputError(f"Expected an Occupancy, got {type(occupancy).__name__}.")
    if not (isinstance(window_s, (int, float)) and math.isfinite(window_s) and window_s > 0):
        raise InputError(f"Expected `window_s` > 0 seconds, got {window_s!r}.")
    codes = [*range(len(occupancy.workcell.zones)), ZONE_NONE]
    n = len(codes)
    table: dict[str, np.ndarray] = {
        "zone": np.array([*occupancy.names, "outside"], dtype=object),
        "kind": np.array([*(z.kind for z in occupancy.workcell.zones), ""], dtype=object),
        "time_s": np.array([occupancy.time_in(c) for c in codes]),
        "visits": np.array([sum(v.zone == c for v in occupancy.visits) for c in codes], dtype=np.int64),
        "intrusions": np.array([sum(x.zone == c for x in occupancy.intrusions) for c in codes], dtype=np.int64),
    }
    for name in ZONE_COLUMNS[5:]:
        table[name] = np.full(n, np.nan)
    if ergonomics is not None:
        _posture(table, occupancy, ergonomics, codes)
    spans = [np.array([(v.start_s, v.end_s) for v in occupancy.visits if v.zone == c]).reshape(-1, 2) for c in codes]
    spans[-1] = _outside_spans(occupancy)
    if hrv is not None:
        t, cols = _columns(hrv, ("heart_rate_bpm", "rmssd_ms"), "hrv")
        for r, s in enumerate(spans):
            w = _overlap(t, window_s, s)
            table["heart_rate_bpm"][r] = _weighted_mean(cols["heart_rate_bpm"], w)
            table["rmssd_ms"][r] = _weighted_median(cols["rmssd_ms"], w)
        if isinstance(hrv, Mapping) and "hrr_pct" in hrv:  # the relative heart rate, when it was computed
            _, hrr = _columns(hrv, ("hrr_pct",), "hrv")
            for r, s in enumerate(spans):
                table["hrr_pct"][r] = _weighted_mean(hrr["hrr_pct"], _overlap(t, window_s, s))
    if eda is not None:
        t, cols = _columns(eda, ("scr_rate_per_min",), "eda")
        for r, s in enumerate(spans):
            table["scr_rate_per_min"][r] = _weighted_mean(cols["scr_rate_per_min"], _overlap(t, window_s, s))
    return table


def _posture(table: dict[str, np.ndarray], occ: Occupancy, ergo: Any, codes: list[int]) -> None:
    try:
        stamps = np.asarray(ergo.stamps, dtype=np.float64)
        angles, rula, reba = ergo.angles, ergo.rula, ergo.reba
        grand, action = np.asarray(rula.grand), np.asarray(rula.action_level)
        final, risk = np.asarray(reba.final), np.asarray(reba.risk_level)
        trunk = np.asarray(angles.trunk_flexion, dtype=np.float64)
        arms = np.stack(
            [
                np.asarray(getattr(angles, f"upper_arm_{m}_{side}"), dtype=np.float64)
                for m in ("flexion", "abduction")
                for side in ("left", "right")
            ]
        )
    except AttributeError as exc:
        raise InputError(f"Expected `ergonomics` with stamps, angles, rula and reba: {exc}") from None
    if not (stamps.ndim == 1 and all(len(a) == stamps.size for a in (grand, final, trunk, arms[0]))):
        raise InputError("Expected `ergonomics` arrays of one length, that of its stamps.")
    with np.errstate(invalid="ignore"):
        elevation = np.where(
            np.isnan(arms).all(axis=0), np.nan, np.nanmax(np.where(np.isnan(arms), -np.inf, arms), axis=0)
        )
    zone = occ.zone_at(stamps)
    w = frame_seconds(stamps)
    for r, c in enumerate(codes):
        here = zone == c
        table["rula_high_share"][r] = _share(w, here & (grand > 0), action >= 3)
        table["reba_high_share"][r] = _share(w, here & (final > 0), risk >= 3)
        table["trunk_flexion_median_deg"][r] = _median(trunk[here])
        table["upper_arm_elevation_median_deg"][r] = _median(elevation[here])


def _outside_spans(occ: Occupancy) -> np.ndarray:
    outside = occ.zone == ZONE_NONE
    if not outside.any():
        return np.zeros((0, 2))
    edges = np.diff(np.r_[0, outside.astype(np.int8), 0])
    a, b = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return np.stack([occ.stamps[a], occ.stamps[b - 1] + occ.frame_s[b - 1]], axis=1)


def _columns(windows: Any, names: tuple[str, ...], what: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Return the stamps and the named columns of window results or of a mapping of columns."""
    try:
        if isinstance(windows, Mapping):
            t = np.asarray(windows["stamp"], dtype=np.float64)
            cols = {k: np.asarray(windows[k], dtype=np.float64) for k in names}
        elif isinstance(windows, Sequence):
            t = np.array([w.stamp for w in windows], dtype=np.float64)
            cols = {k: np.array([getattr(w, k) for w in windows], dtype=np.float64) for k in names}
        else:
            raise TypeError(type(windows).__name__)
    except (KeyError, AttributeError, TypeError, ValueError) as exc:
        raise InputError(
            f"Expected `{what}` as window results or columns with stamp and {list(names)}: {exc}"
        ) from None
    if any(c.shape != t.shape for c in cols.values()) or t.ndim != 1:
        raise InputError(f"Expected `{what}` columns of one length.")
    return t, cols


def _overlap(ends: np.ndarray, window_s: float, spans: np.ndarray) -> np.ndarray:
    """Per window ``[end - window_s, end]``: its total overlap with ``spans`` (V, 2), seconds."""
    if not spans.size or not ends.size:
        return np.zeros(ends.shape)
    a = np.maximum(ends[:, None] - window_s, spans[None, :, 0])
    b = np.minimum(ends[:, None], spans[None, :, 1])
    return np.clip(b - a, 0.0, None).sum(axis=1)


def _share(w: np.ndarray, scored: np.ndarray, high: np.ndarray) -> float:
    total = float(w[scored].sum())
    return float(w[scored & high].sum()) / total if total > 0 else math.nan


def _median(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else math.nan


def _weighted_mean(x: np.ndarray, w: np.ndarray) -> float:
    ok = np.isfinite(x) & (w > 0)
    return float(np.sum(x[ok] * w[ok]) / np.sum(w[ok])) if ok.any() else math.nan


def _weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    r"""Return the lower weighted median: the smallest :math:`x_{(k)}` whose cumulative weight reaches half."""
    ok = np.isfinite(x) & (w > 0)
    if not ok.any():
        return math.nan
    order = np.argsort(x[ok], kind="stable")
    xs, cw = x[ok][order], np.cumsum(w[ok][order])
    return float(xs[np.searchsorted(cw, 0.5 * cw[-1])])
