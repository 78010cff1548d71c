"""REBA per frame (Hignett & McAtamney 2000).

The worksheet's parts, tables A-C, the final score and the risk level (the definitions are in
:mod:`hdtfusion.ergonomics`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..errors import InputError
from ._common import (
    NOT_SCORED,
    RAPID_CHANGE_DEG,
    RAPID_CHANGE_S,
    ScoredLevels,
    all_finite,
    blocks,
    check_load,
    check_override,
    check_stamps,
    held_or_repeated,
    look_up,
    lower_arm_score,
    sided,
    table_index,
    trailing_span,
    upper_arm_score,
    write_scored,
)
from ._tables import NEUTRAL_DEG, TWIST_DEG
from ._tables import REBA_A as _REBA_A
from ._tables import REBA_B as _REBA_B
from ._tables import REBA_C as _REBA_C
from .angles import JointAngles, check_angles, frames_of

__all__ = ["RebaScores", "reba", "reba_table_a", "reba_table_b", "reba_table_c"]


def reba_table_a(trunk: Any, neck: Any, legs: Any) -> np.ndarray:
    """REBA Table A for trunk 1-5, neck 1-3, legs 1-4.

    Parameters
    ----------
    trunk, neck, legs : array_like of int
        The posture scores (arrays broadcast).

    Returns
    -------
    ndarray of int
        Score A.

    Examples
    --------
    >>> int(reba_table_a(3, 2, 2))
    5
    """
    return look_up(_REBA_A, table_index(trunk, "trunk", 5), table_index(neck, "neck", 3), table_index(legs, "legs", 4))


def reba_table_b(upper_arm: Any, lower_arm: Any, wrist: Any) -> np.ndarray:
    """REBA Table B for upper arm 1-6, lower arm 1-2, wrist 1-3.

    Parameters
    ----------
    upper_arm, lower_arm, wrist : array_like of int
        The posture scores (arrays broadcast).

    Returns
    -------
    ndarray of int
        Score B.

    Examples
    --------
    >>> int(reba_table_b(4, 2, 3))
    7
    """
    return look_up(
        _REBA_B,
        table_index(upper_arm, "upper_arm", 6),
        table_index(lower_arm, "lower_arm", 2),
        table_index(wrist, "wrist", 3),
    )


def reba_table_c(score_a: Any, score_b: Any) -> np.ndarray:
    """REBA Table C for score A 1-12 and score B 1-12.

    Parameters
    ----------
    score_a, score_b : array_like of int
        Score A with the load, score B with the coupling (arrays broadcast).

    Returns
    -------
    ndarray of int
        Score C.

    Examples
    --------
    >>> int(reba_table_c(6, 7))
    9
    """
    return look_up(_REBA_C, table_index(score_a, "score_a", 12), table_index(score_b, "score_b", 12))


@dataclass(frozen=True)
class RebaScores(ScoredLevels):
    """REBA per frame, ``(T,)`` int arrays, 0 where not computable (sided parts as for RULA).

    The risk level of a frame not scored is :data:`NOT_SCORED` (-1): REBA's level 0 is "negligible".
    """

    trunk: np.ndarray
    neck: np.ndarray
    legs: np.ndarray
    upper_arm: np.ndarray
    upper_arm_left: np.ndarray
    upper_arm_right: np.ndarray
    lower_arm: np.ndarray
    lower_arm_left: np.ndarray
    lower_arm_right: np.ndarray
    wrist: np.ndarray
    wrist_left: np.ndarray
    wrist_right: np.ndarray
    score_a: np.ndarray
    score_b: np.ndarray
    score_c: np.ndarray
    final: np.ndarray
    risk_level: np.ndarray

    _SCORE, _LEVEL = "final", "risk_level"


def reba(
    angles: JointAngles,
    *,
    stamps: Any = None,
    load_kg: float = 0.0,
    shock: bool = False,
    coupling: int = 0,
    activity: Any = None,
    arm_supported: bool = False,
) -> RebaScores:
    """REBA scores per frame (Hignett & McAtamney 2000).

    Parameters
    ----------
    angles : JointAngles
    stamps : array_like, shape (T,), optional
        Seconds; with them, the activity score adds 1 where a posture has been held for more than a
        minute or recurs 4 or more times within the last minute, and 1 where the trunk moved more
        than 45° within the last second (rapid large change: :func:`trailing_span` of the trunk
        flexion, frames with no trunk angle left out). Without them it is 0 (or ``activity``).
    load_kg, shock : float, bool
        Load under 5 kg 0, 5-10 kg 1, over 10 kg 2; +1 for shock or rapid build-up of force.
    coupling : {0, 1, 2, 3}
        Good, fair, poor, unacceptable (default 0: positions cannot tell).
    activity : array_like, optional
        Overrides the activity score (0-3).
    arm_supported : bool
        Upper-arm adjustment -1. Default False.

    Returns
    -------
    RebaScores
        Every partial score and the final score per frame, with the risk level.
    """
    a = check_angles(angles)
    T = len(a)
    st = check_stamps(stamps, T)
    if coupling not in (0, 1, 2, 3):
        raise InputError(f"Expected coupling 0-3, got {coupling!r}.")
    load_kg = check_load(load_kg)
    load = (0 if load_kg < 5 else (1 if load_kg <= 10 else 2)) + int(bool(shock))
    act_over = None if activity is None else check_override(activity, "activity", T, 3)
    out = np.empty((len(fields(RebaScores)), T), dtype=np.int64)
    code = np.empty(T, dtype=np.int64)
    for i, j in blocks(T):
        _reba_parts(frames_of(a, i, j), load, coupling, arm_supported, out[:15, i:j], code[i:j])
    if act_over is not None:
        act = act_over
    elif st is not None:
        act = held_or_repeated(code, st).astype(np.int64)
        act = act + (trailing_span(a.trunk_flexion, st, RAPID_CHANGE_S) > RAPID_CHANGE_DEG)
    else:
        act = np.zeros(T, dtype=np.int64)
    for i, j in blocks(T):
        sc = out[14, i:j]  # 0 where not computable, else >= 1
        final = sc + act[i:j]
        risk = np.where(final >= 11, 4, np.where(final >= 8, 3, np.where(final >= 4, 2, np.where(final >= 2, 1, 0))))
        ok = sc > 0
        write_scored(out[15:16, i:j], (final,), (ok,))
        out[16, i:j] = np.where(ok, risk, NOT_SCORED)
    return RebaScores(*out)


def _reba_parts(
    a: JointAngles, load: int, coupling: int, arm_supported: bool, out: np.ndarray, code: np.ndarray
) -> None:
    """Score the first 15 fields of :class:`RebaScores` into ``out``.

    The first 15 fields of :class:`RebaScores` (trunk ... score C) into ``out`` (15, T) and the
    posture code the activity is counted on into ``code`` (-1 where not computable).
    """
    tf = a.trunk_flexion
    trunk = np.where(tf > 60, 4, np.where(tf > 20, 3, np.where(tf < -20, 3, np.where(np.abs(tf) > NEUTRAL_DEG, 2, 1))))
    trunk = trunk + ((np.abs(a.trunk_twist) > TWIST_DEG) | (np.abs(a.trunk_lateral_bend) > TWIST_DEG))
    nf = a.neck_flexion
    neck = np.where((nf > 20) | (nf < -NEUTRAL_DEG), 2, 1)
    neck = neck + ((np.abs(a.neck_twist) > TWIST_DEG) | (np.abs(a.neck_lateral_bend) > TWIST_DEG))
    knee = np.fmax(a.knee_flexion_left, a.knee_flexion_right)
    legs = 1 + np.where(knee > 60, 2, np.where(knee > 30, 1, 0))
    ua_l = upper_arm_score(a.upper_arm_flexion_left, a.upper_arm_abduction_left, False, arm_supported)
    ua_r = upper_arm_score(a.upper_arm_flexion_right, a.upper_arm_abduction_right, False, arm_supported)
    la_l, la_r = lower_arm_score(a.elbow_flexion_left), lower_arm_score(a.elbow_flexion_right)
    w_l = np.where(a.wrist_flexion_left > 15, 2, 1)  # NaN compares false: 1
    w_r = np.where(a.wrist_flexion_right > 15, 2, 1)
    ok_a = all_finite(tf, a.trunk_twist, a.trunk_lateral_bend, nf, a.neck_lateral_bend) & np.isfinite(knee)
    ok_l = all_finite(a.upper_arm_flexion_left, a.elbow_flexion_left)
    ok_r = all_finite(a.upper_arm_flexion_right, a.elbow_flexion_right)
    trunk_c, neck_c, legs_c = (np.where(ok_a, np.minimum(x, hi), 1) for x, hi in ((trunk, 5), (neck, 3), (legs, 4)))
    # the scores are in the tables' ranges by construction: look them up unchecked
    pa = _REBA_A[trunk_c - 1, neck_c - 1, legs_c - 1]
    pb_l = _REBA_B[np.where(ok_l, ua_l, 1) - 1, np.where(ok_l, la_l, 1) - 1, w_l - 1]
    pb_r = _REBA_B[np.where(ok_r, ua_r, 1) - 1, np.where(ok_r, la_r, 1) - 1, w_r - 1]
    worse_right = np.where(ok_l & ok_r, pb_r > pb_l, ok_r)
    pb = np.where(worse_right, pb_r, pb_l)
    ok_b = ok_l | ok_r
    sa = np.minimum(pa + load, 12)
    sb = np.minimum(pb + coupling, 12)
    sc = _REBA_C[sa - 1, sb - 1]
    np.copyto(code, np.where(ok_a & ok_b, (pa * 16 + pb) * 16 + trunk_c, -1))
    arm = (*sided(worse_right, ua_l, ua_r), *sided(worse_right, la_l, la_r), *sided(worse_right, w_l, w_r))
    oks = (ok_a, ok_a, ok_a, *(ok_b, ok_l, ok_r) * 3, ok_a, ok_b, ok_a & ok_b)
    write_scored(out, (trunk_c, neck_c, legs_c, *arm, sa, sb, sc), oks)
