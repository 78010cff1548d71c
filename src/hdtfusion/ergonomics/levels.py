"""Time spent in each level of a per-frame series, and the score records as plain dicts."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np

from .._validation import as_array, as_float_array
from ..errors import InputError
from .reba import RebaScores
from .rula import RulaScores

__all__ = ["scores_to_dict", "time_in_levels", "unscored_seconds"]


def time_in_levels(levels: Any, stamps: Any, *, scored: Any = None) -> dict[int, tuple[float, float]]:
    """Seconds and share of the scored time spent at each level of a per-frame series.

    Parameters
    ----------
    levels : array_like of int, shape (T,)
        A level per frame.
    stamps : array_like, shape (T,)
        Seconds, finite and non-decreasing. Each frame counts until the next one's stamp (the last
        frame for the median frame interval), so the seconds of all frames add up to the recording's
        duration plus one frame.
    scored : array_like of bool, shape (T,), optional
        The frames that could be scored. Default ``levels >= 0``: RULA's action levels, REBA's risk
        levels and the ISO 11226 zones are :data:`~hdtfusion.ergonomics.NOT_SCORED` (-1) where a
        frame could not be scored, so a plain call on any of them is right (REBA's 0, "negligible",
        counts). ``scores.time_in_levels(stamps)`` does the same on a score result.

    Returns
    -------
    dict
        ``{level: (seconds, share)}`` over the scored frames, the shares of the scored time (they
        add up to 1). The time of the frames not scored is the rest of the duration
        (:func:`unscored_seconds`).

    Examples
    --------
    >>> time_in_levels([1, 1, 2, 2], [0.0, 1.0, 2.0, 3.0])
    {1: (2.0, 0.5), 2: (2.0, 0.5)}
    >>> time_in_levels([-1, 0, 2, 2], [0.0, 1.0, 2.0, 3.0])
    {0: (1.0, 0.3333333333333333), 2: (2.0, 0.6666666666666666)}
    """
    lv, dur, counted = _frame_seconds(levels, stamps, scored)
    total = float(dur[counted].sum())
    out: dict[int, tuple[float, float]] = {}
    for level in np.unique(lv[counted]).tolist():
        sec = float(dur[counted & (lv == level)].sum())
        out[int(level)] = (sec, sec / total if total > 0 else float("nan"))
    return out


def unscored_seconds(levels: Any, stamps: Any, *, scored: Any = None) -> float:
    """Return the seconds of the frames that :func:`time_in_levels` leaves out (same arguments).

    Parameters
    ----------
    levels : array_like of int, shape (T,)
        The levels per frame.
    stamps : array_like, shape (T,)
        Their stamps, seconds.
    scored : array_like of bool, shape (T,), optional
        Which frames were scored.

    Returns
    -------
    float
        Seconds.
    """
    _, dur, counted = _frame_seconds(levels, stamps, scored)
    return float(dur[~counted].sum())


def _frame_seconds(levels: Any, stamps: Any, scored: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the levels, each frame's seconds and the scored mask, checked."""
    lv = as_array(levels, "levels").ravel()
    integral = lv.dtype.kind in "iub" or (
        lv.dtype.kind == "f" and bool(np.all(np.isfinite(lv))) and bool(np.all(lv == np.round(lv)))
    )
    if lv.size and not integral:
        raise InputError(f"Expected integer levels, got {lv.dtype} ({lv[:3].tolist()}...).")
    st = as_float_array(stamps, "stamps").ravel()
    if lv.shape != st.shape:
        raise InputError(f"Expected levels and stamps of the same length, got {lv.shape} and {st.shape}.")
    if st.size and (not np.all(np.isfinite(st)) or np.any(np.diff(st) < 0)):
        raise InputError("Expected finite, non-decreasing stamps.")
    if scored is None:
        counted = lv >= 0
    else:
        counted = np.asarray(scored)
        if counted.dtype != np.bool_ or counted.shape != lv.shape:
            raise InputError(
                f"Expected `scored` as {lv.shape[0]} booleans, got {counted.dtype} of shape {counted.shape}."
            )
    dt = np.diff(st)
    last = float(np.median(dt)) if dt.size else 0.0
    return lv, np.r_[dt, last] if st.size else st, counted


def scores_to_dict(scores: RulaScores | RebaScores) -> Mapping[str, np.ndarray]:
    """Return the fields of a score result by name.

    Parameters
    ----------
    scores : RulaScores or RebaScores
        A score result.

    Returns
    -------
    mapping of str to ndarray
        Each field's series by name.
    """
    if not isinstance(scores, (RulaScores, RebaScores)):
        raise InputError(f"Expected RulaScores or RebaScores, got {type(scores).__name__}.")
    return {f.name: getattr(scores, f.name) for f in fields(scores)}
