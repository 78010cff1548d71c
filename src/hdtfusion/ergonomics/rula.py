"""RULA per frame (McAtamney & Corlett 1993).

The worksheet's parts, tables A-C, the grand score and the action level (the definitions are in
:mod:`hdtfusion.ergonomics`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..errors import InputError
from ._common import (
    NOT_SCORED,
    ScoredLevels,
    all_finite,
    blocks,
    check_load,
    check_override,
    check_stamps,
    check_wrist,
    held_or_repeated,
    look_up,
    lower_arm_score,
    sided,
    table_index,
    upper_arm_score,
    write_scored,
)
from ._tables import NEUTRAL_DEG, TWIST_DEG
from ._tables import RULA_A as _RULA_A
from ._tables import RULA_B as _RULA_B
from ._tables import RULA_C as _RULA_C
from .angles import JointAngles, check_angles, frames_of

__all__ = ["RulaScores", "rula", "rula_table_a", "rula_table_b", "rula_table_c"]


def rula_table_a(upper_arm: Any, lower_arm: Any, wrist: Any, wrist_twist: Any) -> np.ndarray:
    """Look up RULA Table A (the arm and wrist posture score).

    RULA Table A (arm and wrist posture score) for upper arm 1-6, lower arm 1-3, wrist 1-4 and
    wrist twist 1-2 (arrays broadcast).

    Parameters
    ----------
    upper_arm, lower_arm, wrist, wrist_twist : array_like of int
        The posture scores (arrays broadcast).

    Returns
    -------
    ndarray of int
        The posture score A.

    Examples
    --------
    >>> int(rula_table_a(3, 2, 2, 1))
    4
    """
    return look_up(
        _RULA_A,
        table_index(upper_arm, "upper_arm", 6),
        table_index(lower_arm, "lower_arm", 3),
        table_index(wrist, "wrist", 4),
        table_index(wrist_twist, "wrist_twist", 2),
    )


def rula_table_b(neck: Any, trunk: Any, legs: Any) -> np.ndarray:
    """RULA Table B (neck, trunk and leg posture score) for neck 1-6, trunk 1-6, legs 1-2.

    Parameters
    ----------
    neck, trunk, legs : array_like of int
        The posture scores (arrays broadcast).

    Returns
    -------
    ndarray of int
        The posture score B.

    Examples
    --------
    >>> int(rula_table_b(3, 4, 1))
    5
    """
    return look_up(_RULA_B, table_index(neck, "neck", 6), table_index(trunk, "trunk", 6), table_index(legs, "legs", 2))


def rula_table_c(score_c: Any, score_d: Any) -> np.ndarray:
    """Look up RULA Table C (the grand score 1-7).

    RULA Table C (grand score 1-7) for score C >= 1 and score D >= 1 (C >= 8 and D >= 7 use the
    last row and column).

    Parameters
    ----------
    score_c, score_d : array_like of int
        Scores C and D (arrays broadcast).

    Returns
    -------
    ndarray of int
        The grand score.

    Examples
    --------
    >>> int(rula_table_c(5, 4)), int(rula_table_c(12, 12))
    (5, 7)
    """
    return look_up(
        _RULA_C, table_index(score_c, "score_c", 8, clip=True), table_index(score_d, "score_d", 7, clip=True)
    )


def _rula_wrist(wrist: np.ndarray) -> np.ndarray:
    return np.where(wrist > 15, 3, np.where(wrist > NEUTRAL_DEG, 2, 1))


def _rula_neck(flex: np.ndarray, side: np.ndarray, twist: np.ndarray) -> np.ndarray:
    s = np.where(flex < -NEUTRAL_DEG, 4, np.where(flex > 20, 3, np.where(flex > 10, 2, 1)))
    return s + (np.abs(twist) > TWIST_DEG) + (np.abs(side) > TWIST_DEG)


def _trunk_band(flex: np.ndarray) -> np.ndarray:
    """1 upright (within NEUTRAL_DEG), 2 flexed to 20 or extended, 3 flexed 20-60, 4 over 60."""
    return np.where(flex > 60, 4, np.where(flex > 20, 3, np.where(np.abs(flex) > NEUTRAL_DEG, 2, 1)))


@dataclass(frozen=True)
class RulaScores(ScoredLevels):
    """RULA per frame, ``(T,)`` int arrays, 0 where not computable (the action level :data:`NOT_SCORED`).

    Sided parts have ``_left`` and ``_right``; the unsuffixed one is the worse side, and the grand score
    comes from the worse side.
    """

    upper_arm: np.ndarray
    upper_arm_left: np.ndarray
    upper_arm_right: np.ndarray
    lower_arm: np.ndarray
    lower_arm_left: np.ndarray
    lower_arm_right: np.ndarray
    wrist: np.ndarray
    wrist_left: np.ndarray
    wrist_right: np.ndarray
    wrist_twist: np.ndarray
    neck: np.ndarray
    trunk: np.ndarray
    legs: np.ndarray
    score_a: np.ndarray
    score_b: np.ndarray
    score_c: np.ndarray
    score_d: np.ndarray
    grand: np.ndarray
    action_level: np.ndarray

    _SCORE, _LEVEL = "grand", "action_level"


_RULA_FORCE = {"intermittent": (0, 1, 3), "static": (0, 2, 3), "repeated": (0, 2, 3), "shock": (3, 3, 3)}


def rula(
    angles: JointAngles,
    *,
    stamps: Any = None,
    load_kg: float = 0.0,
    force: str = "intermittent",
    arm_supported: bool = False,
    shoulder_raised: bool = False,
    legs_supported: bool = True,
    wrist: Any = None,
    wrist_twist: int = 1,
    muscle_use: Any = None,
) -> RulaScores:
    """RULA scores per frame (McAtamney & Corlett 1993).

    Parameters
    ----------
    angles : JointAngles
    stamps : array_like, shape (T,), optional
        Seconds; with them, the muscle-use score is 1 where the posture (the part scores) has been
        held for more than a minute or has recurred 4 or more times within the last minute (a
        posture lasting under ``MIN_POSTURE_S`` = 0.5 s is not counted as a change).
        Without them it is 0 (or ``muscle_use``).
    load_kg, force : float, {"intermittent", "static", "repeated", "shock"}
        The load or force: under 2 kg 0; 2-10 kg 1 (intermittent) or 2 (static, repeated); over
        10 kg, or shocks, 3.
    arm_supported, shoulder_raised : bool
        Upper-arm adjustments (-1, +1) that positions cannot tell. Default False.
    legs_supported : bool
        Legs and feet supported and balanced (1) or not (2). Default True.
    wrist : array_like, shape (T,), optional
        The wrist's flexion/extension in degrees, overriding the angles' (NaN for MVN); without
        either, the wrist scores 1 (neutral).
    wrist_twist : {1, 2}
        1 mid-range (default), 2 at or near the end of the range.
    muscle_use : array_like of {0, 1}, optional
        Overrides the muscle-use score.

    Returns
    -------
    RulaScores
        Every partial score and the grand score per frame, with the action level.
    """
    a = check_angles(angles)
    T = len(a)
    st = check_stamps(stamps, T)
    if force not in _RULA_FORCE:
        raise InputError(f"Expected force in {sorted(_RULA_FORCE)}, got {force!r}.")
    if wrist_twist not in (1, 2):
        raise InputError(f"Expected wrist_twist 1 or 2, got {wrist_twist!r}.")
    load_kg = check_load(load_kg)
    band = 0 if load_kg < 2 else (1 if load_kg <= 10 else 2)
    force_score = _RULA_FORCE[force][band]
    w_over = None if wrist is None else check_wrist(wrist, T)
    mu_over = None if muscle_use is None else check_override(muscle_use, "muscle_use", T, 1)
    out = np.empty((len(fields(RulaScores)), T), dtype=np.int64)
    code = np.empty(T, dtype=np.int64)
    for i, j in blocks(T):
        w = None if w_over is None else w_over[i:j]
        _rula_parts(
            frames_of(a, i, j), w, shoulder_raised, arm_supported, legs_supported, wrist_twist, out[:15, i:j], code[i:j]
        )
    if mu_over is not None:
        mu = mu_over
    elif st is not None:
        mu = held_or_repeated(code, st).astype(np.int64)
    else:
        mu = np.zeros(T, dtype=np.int64)
    for i, j in blocks(T):
        sa, sb = out[13, i:j], out[14, i:j]  # 0 where not computable, else >= 1
        ok = (sa > 0) & (sb > 0)
        sc, sd = sa + mu[i:j] + force_score, sb + mu[i:j] + force_score
        grand = _RULA_C[np.minimum(sc, 8) - 1, np.minimum(sd, 7) - 1]
        level = np.where(grand >= 7, 4, np.where(grand >= 5, 3, np.where(grand >= 3, 2, 1)))
        write_scored(out[15:18, i:j], (sc, sd, grand), (ok,) * 3)
        out[18, i:j] = np.where(ok, level, NOT_SCORED)
    return RulaScores(*out)


def _rula_parts(
    a: JointAngles,
    w_over: np.ndarray | None,
    shoulder_raised: bool,
    arm_supported: bool,
    legs_supported: bool,
    wrist_twist: int,
    out: np.ndarray,
    code: np.ndarray,
) -> None:
    """Score the first 15 fields of :class:`RulaScores` into ``out``.

    The first 15 fields of :class:`RulaScores` (upper arm ... score B) into ``out`` (15, T) and
    the posture code the muscle use is counted on into ``code`` (-1 where not computable).
    """
    T = len(a)
    ua_l = upper_arm_score(a.upper_arm_flexion_left, a.upper_arm_abduction_left, shoulder_raised, arm_supported)
    ua_r = upper_arm_score(a.upper_arm_flexion_right, a.upper_arm_abduction_right, shoulder_raised, arm_supported)
    la_l, la_r = lower_arm_score(a.elbow_flexion_left), lower_arm_score(a.elbow_flexion_right)
    w_l = a.wrist_flexion_left if w_over is None else w_over
    w_r = a.wrist_flexion_right if w_over is None else w_over
    wr_l, wr_r = _rula_wrist(w_l), _rula_wrist(w_r)  # 1 for NaN: no wrist angle is a neutral wrist
    neck = _rula_neck(a.neck_flexion, a.neck_lateral_bend, a.neck_twist)
    trunk = (
        _trunk_band(a.trunk_flexion) + (np.abs(a.trunk_twist) > TWIST_DEG) + (np.abs(a.trunk_lateral_bend) > TWIST_DEG)
    )
    legs = np.full(T, 1 if legs_supported else 2)
    twist = np.full(T, wrist_twist)
    ok_l = all_finite(a.upper_arm_flexion_left, a.elbow_flexion_left)
    ok_r = all_finite(a.upper_arm_flexion_right, a.elbow_flexion_right)
    ok_b = all_finite(a.neck_flexion, a.neck_lateral_bend, a.trunk_flexion, a.trunk_lateral_bend, a.trunk_twist)
    ua_l, la_l = np.where(ok_l, np.minimum(ua_l, 6), 1), np.where(ok_l, np.minimum(la_l, 3), 1)
    ua_r, la_r = np.where(ok_r, np.minimum(ua_r, 6), 1), np.where(ok_r, np.minimum(la_r, 3), 1)
    neck_c, trunk_c = np.where(ok_b, np.minimum(neck, 6), 1), np.where(ok_b, np.minimum(trunk, 6), 1)
    # the scores are in the tables' ranges by construction: look them up unchecked
    sa_l = _RULA_A[ua_l - 1, la_l - 1, np.minimum(wr_l, 4) - 1, twist - 1]
    sa_r = _RULA_A[ua_r - 1, la_r - 1, np.minimum(wr_r, 4) - 1, twist - 1]
    worse_right = np.where(ok_l & ok_r, sa_r > sa_l, ok_r)
    sa = np.where(worse_right, sa_r, sa_l)
    ok_a = ok_l | ok_r
    sb = _RULA_B[neck_c - 1, trunk_c - 1, legs - 1]
    arm = (*sided(worse_right, ua_l, ua_r), *sided(worse_right, la_l, la_r), *sided(worse_right, wr_l, wr_r))
    np.copyto(code, np.where(ok_a & ok_b, ((sa * 16 + sb) * 16 + arm[0]) * 16 + trunk_c, -1))
    oks = (*(ok_a, ok_l, ok_r) * 3, ok_a, ok_b, ok_b, ok_b, ok_a, ok_b)
    write_scored(out, (*arm, twist, neck_c, trunk_c, legs, sa, sb), oks)
