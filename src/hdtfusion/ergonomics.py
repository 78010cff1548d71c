r"""Ergonomics from a skeleton: joint angles, RULA and REBA scores, ISO 11226 posture zones.

Every function works on whole series at once (numpy arrays over frames ``T``); one frame is a
series of one.

**Joint angles** (degrees, NaN where a needed joint is missing), from positions in metres:

- the *body frame*: ``up`` (default ``+z``); lateral :math:`\hat l` = the hip line (left minus
  right) made horizontal; forward :math:`\hat f = \hat l \times \hat u`;
- the *trunk axis* :math:`\vec t` = pelvis to neck base; ``trunk_flexion`` =
  :math:`\operatorname{atan2}(\vec t\cdot\hat f, \vec t\cdot\hat u)` (+ forward),
  ``trunk_lateral_bend`` = the angle of :math:`\vec t` out of the sagittal plane (+ to the left),
  ``trunk_twist`` = the signed angle about :math:`\vec t` from the hip line to the shoulder line
  (+ to the left: the left shoulder goes back);
- the *trunk frame*: :math:`\hat u_t = \vec t/\lVert\vec t\rVert`, forward :math:`\hat f_t` = the body's
  forward made perpendicular to :math:`\hat u_t`, :math:`\hat l_t = \hat u_t\times\hat f_t`;
  ``neck_flexion`` = the head axis (neck to head) from :math:`\hat u_t` in the trunk's sagittal
  plane (+ forward, - extension), ``neck_lateral_bend`` its angle out of that plane (+ left),
  ``neck_twist`` the signed angle about the head axis from the shoulder line to the ear line
  (Azure Kinect only: MVN positions give no head orientation);
- ``upper_arm_flexion`` = the upper arm (shoulder joint to elbow) from :math:`-\hat u_t` in the
  trunk's sagittal plane (+ forward, - backward); ``upper_arm_abduction`` = its angle out of that
  plane, away from the body;
- ``elbow_flexion`` = 180° minus the shoulder-elbow-wrist angle (0 = straight);
  ``knee_flexion`` = 180° minus the hip-knee-ankle angle; ``wrist_flexion`` = the angle between
  the forearm and the hand (Azure Kinect, wrist to hand tip; its magnitude, the wrist's bands
  being symmetric), NaN for MVN.

All are invariant to where the person stands and which way they face.

**RULA** (McAtamney & Corlett 1993) and **REBA** (Hignett & McAtamney 2000) follow the original
tables exactly (:func:`rula_table_a` ... :func:`reba_table_c`). The trackers' noise is a few degrees,
so a band whose lower edge is 0° ("upright", "neutral") means under :data:`NEUTRAL_DEG` either way;
twist and side-bend adjustments apply above :data:`TWIST_DEG`, abduction above
:data:`ABDUCTION_DEG`. What positions cannot tell (load, force, coupling, arm support, shoulder
raise, wrist twist, the wrist angle without a hand direction) are parameters with documented
defaults, never guessed. See docs/ergonomics.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ._ergo_tables import ABDUCTION_DEG, NEUTRAL_DEG, TWIST_DEG
from ._ergo_tables import REBA_A as _REBA_A
from ._ergo_tables import REBA_B as _REBA_B
from ._ergo_tables import REBA_C as _REBA_C
from ._ergo_tables import RULA_A as _RULA_A
from ._ergo_tables import RULA_B as _RULA_B
from ._ergo_tables import RULA_C as _RULA_C
from ._validation import as_float_array
from .errors import InputError

__all__ = [
    "ABDUCTION_DEG",
    "NEUTRAL_DEG",
    "TWIST_DEG",
    "JointAngles",
    "RebaScores",
    "RulaScores",
    "joint_angles",
    "posture_zones",
    "reba",
    "reba_table_a",
    "reba_table_b",
    "reba_table_c",
    "rula",
    "rula_table_a",
    "rula_table_b",
    "rula_table_c",
    "time_in_levels",
    "trailing_span",
    "unscored_seconds",
]

# joint ids of each system: pelvis, neck base, head, shoulders, elbows, wrists, hips, knees, ankles,
# (hand tips, ears) as (left, right)
_JOINTS: dict[str, dict[str, Any]] = {
    "xsens": {
        "pelvis": 1,
        "neck": 6,
        "head": 7,
        "shoulder": (13, 9),
        "elbow": (14, 10),
        "wrist": (15, 11),
        "hip": (20, 16),
        "knee": (21, 17),
        "ankle": (22, 18),
    },
    "kinect": {
        "pelvis": 0,
        "neck": 3,
        "head": 26,
        "shoulder": (5, 12),
        "elbow": (6, 13),
        "wrist": (7, 14),
        "hip": (18, 22),
        "knee": (19, 23),
        "ankle": (20, 24),
        "handtip": (9, 16),
        "ear": (29, 31),
    },
}
_DEFAULT_IDS = {"xsens": np.arange(1, 24), "kinect": np.arange(32)}
_DEFAULT_COL = {s: {j: k for k, j in enumerate(ids.tolist())} for s, ids in _DEFAULT_IDS.items()}
# (name, joint id) of every joint the angles use, sided ones as name_l / name_r
_FRAME_JOINTS = {
    s: [
        (key, jj)
        for name, j in J.items()
        for key, jj in (((f"{name}_l", j[0]), (f"{name}_r", j[1])) if isinstance(j, tuple) else ((name, j),))
    ]
    for s, J in _JOINTS.items()
}


@dataclass(frozen=True)
class JointAngles:
    """Joint angles per frame, degrees, ``(T,)`` float arrays (NaN where a joint is missing)."""

    trunk_flexion: np.ndarray
    trunk_lateral_bend: np.ndarray
    trunk_twist: np.ndarray
    neck_flexion: np.ndarray
    neck_lateral_bend: np.ndarray
    neck_twist: np.ndarray
    upper_arm_flexion_left: np.ndarray
    upper_arm_flexion_right: np.ndarray
    upper_arm_abduction_left: np.ndarray
    upper_arm_abduction_right: np.ndarray
    elbow_flexion_left: np.ndarray
    elbow_flexion_right: np.ndarray
    knee_flexion_left: np.ndarray
    knee_flexion_right: np.ndarray
    wrist_flexion_left: np.ndarray
    wrist_flexion_right: np.ndarray

    def __len__(self) -> int:
        return int(self.trunk_flexion.shape[0])

    def as_dict(self) -> dict[str, np.ndarray]:
        """The angles by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


_ANGLE_FIELDS = tuple(f.name for f in fields(JointAngles))


def joint_angles(positions: Any, system: str, *, ids: Any = None, up: Any = (0.0, 0.0, 1.0)) -> JointAngles:
    """Joint angles of a skeleton series (see the module for the definitions).

    Parameters
    ----------
    positions : array_like, shape (T, N, 3) or (N, 3)
        Joint positions in metres (NaN = missing).
    system : {"xsens", "kinect"}
        Whose joint ids: MVN segment ids 1-23 or Azure Kinect joints 0-31.
    ids : array_like of int, shape (N,), optional
        The joint id of each column (default: all of the system's ids in order).
    up : array_like, shape (3,)
        The vertical in the positions' frame (``(0, -1, 0)`` for the Azure Kinect camera frame).

    Returns
    -------
    JointAngles
        ``(T,)`` arrays (``(1,)`` for one frame).

    Examples
    --------
    >>> import numpy as np
    >>> p = np.full((23, 3), np.nan)
    >>> p[[0, 5, 15, 19]] = [[0, 0, 1], [0, 0, 1.5], [0, -0.1, 1], [0, 0.1, 1]]  # pelvis, neck, hips
    >>> round(float(joint_angles(p, "xsens").trunk_flexion[0]), 6)
    0.0
    """
    if system not in _JOINTS:
        raise InputError(f"Expected system 'xsens' or 'kinect', got {system!r}.")
    P = as_float_array(positions, "positions")
    if P.ndim == 2:
        P = P[None]
    if P.ndim != 3 or P.shape[2] != 3:
        raise InputError(f"Expected positions of shape (T, N, 3) or (N, 3), got {np.shape(positions)}.")
    col_ids = _DEFAULT_IDS[system] if ids is None else np.asarray(ids)
    if col_ids.shape != (P.shape[1],):
        raise InputError(f"Expected {P.shape[1]} joint ids, got shape {col_ids.shape}.")
    if col_ids.size and not np.issubdtype(col_ids.dtype, np.integer):
        raise InputError(f"Expected integer joint ids, got {col_ids.dtype} ({col_ids[:3].tolist()}...).")
    col = _DEFAULT_COL[system] if ids is None else {int(j): k for k, j in enumerate(col_ids.tolist())}
    up_v = as_float_array(up, "up")
    norm = math.sqrt(sum(c * c for c in up_v.ravel().tolist())) if up_v.size == 3 else 0.0
    if up_v.shape != (3,) or not norm > 1e-12 or not math.isfinite(norm):
        raise InputError(f"Expected a finite, non-zero `up` vector of 3 components, got {up!r}.")
    u = up_v / norm
    T = P.shape[0]
    J = _JOINTS[system]
    cols = {j: col.get(j, -1) for _, j in _FRAME_JOINTS[system]}  # joint id -> column (-1: absent)
    if T <= _BLOCK:
        return JointAngles(*_angles_block(P, cols, u, J))
    # a long series in blocks that stay in the processor's cache (88-125 ms for the demo's 230,400
    # frames, against 156-166 ms in one pass)
    out = [np.empty(T) for _ in _ANGLE_FIELDS]
    for i, j in _blocks(T):
        for row, v in zip(out, _angles_block(P[i:j], cols, u, J)):
            row[i:j] = v
    return JointAngles(*out)


#: Frames per block of a long series in :func:`joint_angles`.
_BLOCK = 8192


def _angles_block(P: np.ndarray, cols: dict[int, int], u: np.ndarray, J: dict[str, Any]) -> tuple[np.ndarray, ...]:
    """The 16 angles (field order of :class:`JointAngles`) of the frames ``P`` (T, N, 3); ``cols``
    gives the column of each joint id the angles use (-1 where absent)."""
    T = P.shape[0]
    # (K, 3, T): each joint's components contiguous, one strided copy per joint (faster on long
    # series than a gather and a transpose); NaN for absent joints
    Gt = np.empty((len(cols), 3, T))
    for k, c in enumerate(cols.values()):
        Gt[k] = P[:, c, :].T if c >= 0 else np.nan
    if np.isinf(Gt).any():
        raise InputError("Expected finite positions (NaN marks a missing joint), got inf.")
    rows = {j: Gt[k] for k, j in enumerate(cols)}  # (3, T) views

    def at(name: str, side: int | None = None) -> np.ndarray:
        j = J[name] if side is None else J[name][side]
        return rows[j]

    pelvis, neck, head = at("pelvis"), at("neck"), at("head")
    sl, sr, el, er, wl, wr = (at(n, k) for n in ("shoulder", "elbow", "wrist") for k in (0, 1))
    hl, hr, kl, kr, al, ar = (at(n, k) for n in ("hip", "knee", "ankle") for k in (0, 1))
    # body frame (vectors are (3, T) arrays of contiguous components; u is a constant 3-vector)
    uc = u[:, None]
    hip_line = hl - hr
    lat = _cunit(hip_line - _cdot(hip_line, uc) * uc)
    fwd = _ccross(lat, np.broadcast_to(uc, lat.shape))
    trunk = neck - pelvis
    tu, tf, tl = _cdot(trunk, uc), _cdot(trunk, fwd), _cdot(trunk, lat)
    trunk_flex, trunk_side = _in_and_out(tf, tu, tl)
    ut = _cunit(trunk)
    shoulder_line = sl - sr
    trunk_twist = _csigned_about(hip_line, shoulder_line, ut)
    # trunk frame
    ft = _cunit(fwd - _cdot(fwd, ut) * ut)
    lt = _ccross(ut, ft)
    head_axis = head - neck
    hf_, hu_, hl_ = _cdot(head_axis, ft), _cdot(head_axis, ut), _cdot(head_axis, lt)
    neck_flex, neck_side = _in_and_out(hf_, hu_, hl_)
    if "ear" in J:
        neck_twist = _csigned_about(shoulder_line, at("ear", 0) - at("ear", 1), _cunit(head_axis))
    else:
        neck_twist = np.full(T, np.nan)

    def arm(shoulder: np.ndarray, elbow: np.ndarray, side: float) -> tuple[np.ndarray, np.ndarray]:
        v = elbow - shoulder
        vf, vu, vl = _cdot(v, ft), _cdot(v, ut), _cdot(v, lt)
        return _in_and_out(vf, -vu, side * vl)

    uaf_l, uaa_l = arm(sl, el, 1.0)
    uaf_r, uaa_r = arm(sr, er, -1.0)
    elbow_l = 180.0 - _cangle(sl - el, wl - el)
    elbow_r = 180.0 - _cangle(sr - er, wr - er)
    knee_l = 180.0 - _cangle(hl - kl, al - kl)
    knee_r = 180.0 - _cangle(hr - kr, ar - kr)
    if "handtip" in J:
        wrist_l = _cangle(wl - el, at("handtip", 0) - wl)
        wrist_r = _cangle(wr - er, at("handtip", 1) - wr)
    else:
        wrist_l = wrist_r = np.full(T, np.nan)
    return (
        trunk_flex,
        trunk_side,
        trunk_twist,
        neck_flex,
        neck_side,
        neck_twist,
        uaf_l,
        uaf_r,
        uaa_l,
        uaa_r,
        elbow_l,
        elbow_r,
        knee_l,
        knee_r,
        wrist_l,
        wrist_r,
    )


# component-wise vector kernels: a vector is a (3, T) array (a view of the gathered joints, or a result)
def _cdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->j", a, b)  # one pass, no temporaries (3x the three products on long series)


def _ccross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def _cunit(a: np.ndarray) -> np.ndarray:
    n = np.sqrt(_cdot(a, a))
    with np.errstate(invalid="ignore", divide="ignore"):
        return a / np.where(n > 1e-12, n, np.nan)


#: Below this squared length (m², or m⁴ for a product of two) a vector counts as zero: the angle
#: it takes part in is undefined (NaN), as for coincident joints.
_TINY = 1e-24


def _defined(angle: np.ndarray, sq: np.ndarray) -> np.ndarray:
    """``angle`` (radians, a new array: changed in place) in degrees where ``sq`` (the squared
    length behind it) is not zero, else NaN."""
    np.degrees(angle, out=angle)
    angle[sq <= _TINY] = np.nan
    return angle


def _in_and_out(f: np.ndarray, u: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectors' (f, u, side) components: the angle from ``u`` towards ``f`` in the (u, f) plane and
    the angle out of that plane (degrees, 0 for a vector square to the plane); NaN for a zero vector."""
    sq = f * f + u * u + side * side
    # + 0.0 makes a -0.0 +0.0: a vector square to the plane gets 0 in the plane, never 180 by a sign
    return _defined(np.arctan2(f + 0.0, u + 0.0), sq), _defined(np.arctan2(side, np.hypot(f, u)), sq)


def _cangle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unsigned angle (deg) between ``a`` and ``b``; ``|a|²|b|² = |a×b|² + (a·b)²`` tells a zero vector."""
    c = _ccross(a, b)
    c2, d = _cdot(c, c), _cdot(a, b)
    return _defined(np.arctan2(np.sqrt(c2), d), c2 + d * d)


def _csigned_about(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Signed angle (deg) from ``a`` to ``b`` about the unit ``axis``, both projected off the axis."""
    pa = a - _cdot(a, axis) * axis
    pb = b - _cdot(b, axis) * axis
    y, x = _cdot(_ccross(pa, pb), axis), _cdot(pa, pb)  # y² + x² = |pa|²|pb|² (both are off the axis)
    return _defined(np.arctan2(y, x), y * y + x * x)


def _index(value: Any, name: str, high: int, *, clip: bool = False) -> np.ndarray:
    """0-based table index of integer scores in 1..high (with ``clip``, higher scores use the last)."""
    v = np.asarray(value)
    if v.size and not np.issubdtype(v.dtype, np.integer):
        if not np.all(np.isfinite(v)) or not np.all(v == np.round(v)):
            raise InputError(f"Expected integer `{name}` scores, got {np.asarray(value).ravel()[:5].tolist()}.")
        v = v.astype(np.int64)
    if v.size and (v.min() < 1 or (not clip and v.max() > high)):
        bad = v[(v < 1) | ((v > high) & (not clip))].ravel()[:5].tolist()
        raise InputError(f"Expected `{name}` in 1..{high}{'+' if clip else ''}, got {bad}.")
    return np.minimum(v, high) - 1


def rula_table_a(upper_arm: Any, lower_arm: Any, wrist: Any, wrist_twist: Any) -> np.ndarray:
    """RULA Table A (arm and wrist posture score) for upper arm 1-6, lower arm 1-3, wrist 1-4 and
    wrist twist 1-2 (arrays broadcast).

    Examples
    --------
    >>> int(rula_table_a(3, 2, 2, 1))
    4
    """
    return _RULA_A[
        _index(upper_arm, "upper_arm", 6),
        _index(lower_arm, "lower_arm", 3),
        _index(wrist, "wrist", 4),
        _index(wrist_twist, "wrist_twist", 2),
    ]


def rula_table_b(neck: Any, trunk: Any, legs: Any) -> np.ndarray:
    """RULA Table B (neck, trunk and leg posture score) for neck 1-6, trunk 1-6, legs 1-2.

    Examples
    --------
    >>> int(rula_table_b(3, 4, 1))
    5
    """
    return _RULA_B[_index(neck, "neck", 6), _index(trunk, "trunk", 6), _index(legs, "legs", 2)]


def rula_table_c(score_c: Any, score_d: Any) -> np.ndarray:
    """RULA Table C (grand score 1-7) for score C >= 1 and score D >= 1 (C >= 8 and D >= 7 use the
    last row and column).

    Examples
    --------
    >>> int(rula_table_c(5, 4)), int(rula_table_c(12, 12))
    (5, 7)
    """
    return _RULA_C[_index(score_c, "score_c", 8, clip=True), _index(score_d, "score_d", 7, clip=True)]


def reba_table_a(trunk: Any, neck: Any, legs: Any) -> np.ndarray:
    """REBA Table A for trunk 1-5, neck 1-3, legs 1-4.

    Examples
    --------
    >>> int(reba_table_a(3, 2, 2))
    5
    """
    return _REBA_A[_index(trunk, "trunk", 5), _index(neck, "neck", 3), _index(legs, "legs", 4)]


def reba_table_b(upper_arm: Any, lower_arm: Any, wrist: Any) -> np.ndarray:
    """REBA Table B for upper arm 1-6, lower arm 1-2, wrist 1-3.

    Examples
    --------
    >>> int(reba_table_b(4, 2, 3))
    7
    """
    return _REBA_B[_index(upper_arm, "upper_arm", 6), _index(lower_arm, "lower_arm", 2), _index(wrist, "wrist", 3)]


def reba_table_c(score_a: Any, score_b: Any) -> np.ndarray:
    """REBA Table C for score A 1-12 and score B 1-12.

    Examples
    --------
    >>> int(reba_table_c(6, 7))
    9
    """
    return _REBA_C[_index(score_a, "score_a", 12), _index(score_b, "score_b", 12)]


# --- part scores from angles ----------------------------------------------------------------------------
def _ok(*arrays: np.ndarray) -> np.ndarray:
    ok = np.ones(np.shape(arrays[0]), dtype=bool)
    for a in arrays:
        ok &= np.isfinite(a)
    return ok


def _upper_arm(flex: np.ndarray, abd: np.ndarray, shoulder_raised: bool, supported: bool) -> np.ndarray:
    """The upper-arm score, the same bands and adjustments in RULA and REBA, within 1..6."""
    s = np.where(flex > 90, 4, np.where(flex > 45, 3, np.where((flex > 20) | (flex < -20), 2, 1)))
    s = s + (abd > ABDUCTION_DEG) + int(shoulder_raised) - int(supported)  # NaN compares false
    return np.clip(s, 1, 6)


def _lower_arm(elbow: np.ndarray) -> np.ndarray:
    # the lower arm's flexion from the upper arm is the elbow's: 60-100 degrees is the best band
    return np.where((elbow >= 60) & (elbow <= 100), 1, 2)


def _rula_wrist(wrist: np.ndarray) -> np.ndarray:
    return np.where(wrist > 15, 3, np.where(wrist > NEUTRAL_DEG, 2, 1))


def _rula_neck(flex: np.ndarray, side: np.ndarray, twist: np.ndarray) -> np.ndarray:
    s = np.where(flex < -NEUTRAL_DEG, 4, np.where(flex > 20, 3, np.where(flex > 10, 2, 1)))
    return s + (np.abs(twist) > TWIST_DEG) + (np.abs(side) > TWIST_DEG)


def _trunk_band(flex: np.ndarray) -> np.ndarray:
    """1 upright (within NEUTRAL_DEG), 2 flexed to 20 or extended, 3 flexed 20-60, 4 over 60."""
    return np.where(flex > 60, 4, np.where(flex > 20, 3, np.where(np.abs(flex) > NEUTRAL_DEG, 2, 1)))


@dataclass(frozen=True)
class RulaScores:
    """RULA per frame, ``(T,)`` int arrays, 0 where not computable. Sided parts have ``_left`` and
    ``_right``; the unsuffixed one is the worse side, and the grand score comes from the worse side."""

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


@dataclass(frozen=True)
class RebaScores:
    """REBA per frame, ``(T,)`` int arrays, 0 where not computable (sided parts as for RULA)."""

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


def _check_angles(angles: Any) -> JointAngles:
    if not isinstance(angles, JointAngles):
        raise InputError(f"Expected hdtfusion.ergonomics.JointAngles, got {type(angles).__name__}.")
    shape = np.shape(angles.trunk_flexion)
    for name in _ANGLE_FIELDS:
        v = getattr(angles, name)
        if not isinstance(v, np.ndarray) or v.ndim != 1 or v.shape != shape or v.dtype.kind != "f":
            got = f"{type(v).__name__} of shape {np.shape(v)}"
            raise InputError(f"Expected JointAngles.{name} as a float array of shape {shape}, got {got}.")
    return angles


def _stamps(stamps: Any, n: int) -> np.ndarray | None:
    if stamps is None:
        return None
    s = as_float_array(stamps, "stamps").ravel()
    if s.shape != (n,) or not np.all(np.isfinite(s)) or np.any(np.diff(s) < 0):
        raise InputError(f"Expected {n} finite, non-decreasing stamps, got shape {s.shape}.")
    return s


#: A posture counts as taken only when it lasts this long (seconds); shorter changes are merged into
#: the posture before them (a tracker's noise at a band edge is not a repeated action).
MIN_POSTURE_S = 0.5


def _debounce(key: np.ndarray, stamps: np.ndarray, min_s: float) -> np.ndarray:
    """``key`` with every run shorter than ``min_s`` seconds replaced by the last longer run before it."""
    T = key.size
    change = np.r_[True, key[1:] != key[:-1]]
    starts = np.flatnonzero(change)
    ends = np.r_[starts[1:], T]
    stable = stamps[np.minimum(ends, T - 1)] - stamps[starts] >= min_s
    stable[0] = True
    last_stable = np.maximum.accumulate(np.where(stable, np.arange(starts.size), 0))
    return np.repeat(key[starts][last_stable], ends - starts)


def _held_or_repeated(
    key: np.ndarray, stamps: np.ndarray, *, held_s: float = 60.0, per_min: int = 4, min_s: float = MIN_POSTURE_S
) -> np.ndarray:
    """Per frame: the posture ``key`` (an int code per frame) has been held for more than ``held_s``
    seconds without a change, or has started ``per_min`` or more times within the last minute
    (postures lasting less than ``min_s`` seconds are not counted as changes)."""
    T = key.size
    out = np.zeros(T, dtype=bool)
    if T == 0:
        return out
    key = _debounce(key, stamps, min_s)
    change = np.r_[True, key[1:] != key[:-1]]
    starts = np.flatnonzero(change)
    run_start = stamps[starts][np.cumsum(change) - 1]
    out |= stamps - run_start > held_s
    # starts of the same posture within the last 60 s (counted at each frame)
    for code in np.unique(key[starts]):
        t = stamps[starts[key[starts] == code]]
        here = key == code
        lo = np.searchsorted(t, stamps[here] - 60.0, side="left")
        hi = np.searchsorted(t, stamps[here], side="right")
        out[here] |= hi - lo >= per_min
    return out


#: REBA's rapid large change: the trunk flexion spans more than this (degrees) within ...
RAPID_CHANGE_DEG = 45.0
#: ... this many seconds before a frame (the frame included).
RAPID_CHANGE_S = 1.0


def trailing_span(values: Any, stamps: Any, window_s: float) -> np.ndarray:
    r"""Per frame, the range of the finite values within the trailing window of ``window_s`` seconds.

    .. math:: s_i = \max_{j \in W_i} v_j - \min_{j \in W_i} v_j,
        \quad W_i = \{ j \le i : t_i - t_j \le \text{window\_s},\ v_j \text{ finite} \}

    (0 where :math:`W_i` is empty). The window follows the stamps, so a gap in them or a missing value
    never invents a change. Cost :math:`O(T \log w)` with :math:`w` the most frames in one window
    (a sparse table of maxima and minima over runs of :math:`2^k` frames).

    Parameters
    ----------
    values : array_like, shape (T,)
        The series (NaN = missing).
    stamps : array_like, shape (T,)
        Seconds, finite and non-decreasing.
    window_s : float
        The window's length in seconds, >= 0.

    Examples
    --------
    >>> trailing_span([0.0, 50.0, np.nan, 10.0], [0.0, 0.5, 1.0, 2.0], 1.0).tolist()
    [0.0, 50.0, 50.0, 0.0]
    """
    v = as_float_array(values, "values").ravel()
    st = _stamps(stamps, v.size)
    if st is None or not (window_s >= 0 and math.isfinite(window_s)):
        raise InputError(f"Expected stamps and a finite window_s >= 0, got window_s={window_s!r}.")
    T = v.size
    if T == 0:
        return np.zeros(0)
    first = np.searchsorted(st, st - window_s, side="left")  # the first frame of each window
    length = np.arange(T) - first + 1
    hi, lo = np.where(np.isnan(v), -np.inf, v), np.where(np.isnan(v), np.inf, v)
    k = np.floor(np.log2(length)).astype(np.int64)
    span_hi, span_lo = hi.copy(), lo.copy()  # level 0: runs of one frame
    out_hi, out_lo = np.full(T, -np.inf), np.full(T, np.inf)
    idx = np.arange(T)
    level, run = 0, 1
    while True:
        at = k == level  # windows whose length is in [2^level, 2^(level+1)): two runs of 2^level cover them
        if at.any():
            i = idx[at]
            out_hi[at] = np.maximum(span_hi[first[at]], span_hi[i - run + 1])
            out_lo[at] = np.minimum(span_lo[first[at]], span_lo[i - run + 1])
        if run * 2 > length.max():
            break
        span_hi = np.maximum(span_hi[:-run], span_hi[run:])  # runs of 2 run frames, starting at each frame
        span_lo = np.minimum(span_lo[:-run], span_lo[run:])
        span_hi = np.r_[span_hi, np.full(run, -np.inf)]
        span_lo = np.r_[span_lo, np.full(run, np.inf)]
        level, run = level + 1, run * 2
    span = out_hi - out_lo
    return np.where(np.isfinite(span), span, 0.0)


def _override(value: Any, name: str, T: int, high: int) -> np.ndarray:
    """A time-based score given by the caller: integers 0..high, one or one per frame."""
    v = as_float_array(value, name)
    if v.shape not in ((), (T,)) or not np.all((v == np.round(v)) & (v >= 0) & (v <= high)):
        raise InputError(f"Expected `{name}` of integers 0-{high}, one or {T}, got {np.ravel(v)[:5].tolist()}.")
    return np.broadcast_to(v.astype(np.int64), (T,))


def _wrist_override(value: Any, T: int) -> np.ndarray:
    """The caller's wrist angles (degrees): one or one per frame, NaN for none, never infinite."""
    v = as_float_array(value, "wrist")
    if v.shape not in ((), (T,)) or np.isinf(v).any():
        raise InputError(f"Expected `wrist` in degrees (NaN for none), one or {T}, got {np.ravel(v)[:5].tolist()}.")
    return np.broadcast_to(v, (T,))


def _load(value: Any) -> float:
    """A load in kilograms: a finite real number >= 0 (NaN scored the heaviest band before, a negative
    load none)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"Expected `load_kg` as a number of kilograms, got {value!r}.")
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"Expected a finite `load_kg` >= 0, got {value!r}.")
    return float(value)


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
    """
    a = _check_angles(angles)
    T = len(a)
    st = _stamps(stamps, T)
    if force not in _RULA_FORCE:
        raise InputError(f"Expected force in {sorted(_RULA_FORCE)}, got {force!r}.")
    if wrist_twist not in (1, 2):
        raise InputError(f"Expected wrist_twist 1 or 2, got {wrist_twist!r}.")
    load_kg = _load(load_kg)
    band = 0 if load_kg < 2 else (1 if load_kg <= 10 else 2)
    force_score = _RULA_FORCE[force][band]
    w_over = None if wrist is None else _wrist_override(wrist, T)
    mu_over = None if muscle_use is None else _override(muscle_use, "muscle_use", T, 1)
    out = np.empty((len(fields(RulaScores)), T), dtype=np.int64)
    code = np.empty(T, dtype=np.int64)
    for i, j in _blocks(T):
        w = None if w_over is None else w_over[i:j]
        _rula_parts(
            _frames(a, i, j), w, shoulder_raised, arm_supported, legs_supported, wrist_twist, out[:15, i:j], code[i:j]
        )
    if mu_over is not None:
        mu = mu_over
    elif st is not None:
        mu = _held_or_repeated(code, st).astype(np.int64)
    else:
        mu = np.zeros(T, dtype=np.int64)
    for i, j in _blocks(T):
        sa, sb = out[13, i:j], out[14, i:j]  # 0 where not computable, else >= 1
        ok = (sa > 0) & (sb > 0)
        sc, sd = sa + mu[i:j] + force_score, sb + mu[i:j] + force_score
        grand = _RULA_C[np.minimum(sc, 8) - 1, np.minimum(sd, 7) - 1]
        level = np.where(grand >= 7, 4, np.where(grand >= 5, 3, np.where(grand >= 3, 2, 1)))
        _write_scored(out[15:19, i:j], (sc, sd, grand, level), (ok,) * 4)
    return RulaScores(*out)


def _blocks(T: int) -> list[tuple[int, int]]:
    """``(start, stop)`` of the blocks of :data:`_BLOCK` frames that cover ``T`` frames. Working in
    blocks keeps the temporaries in the processor's cache and out of fresh memory pages."""
    return [(i, min(i + _BLOCK, T)) for i in range(0, T, _BLOCK)] or [(0, 0)]


def _sided(right: np.ndarray, left_part: np.ndarray, right_part: np.ndarray) -> tuple[np.ndarray, ...]:
    """A sided part as its fields are ordered: the worse side's (``right`` true: the right), left, right."""
    return np.where(right, right_part, left_part), left_part, right_part


def _write_scored(out: np.ndarray, parts: tuple[np.ndarray, ...], oks: tuple[np.ndarray, ...]) -> None:
    """Each part into its row of ``out``, 0 where it could not be computed (its ``ok`` false)."""
    for row, x, ok in zip(out, parts, oks, strict=True):
        np.multiply(x, ok, out=row)


def _frames(a: JointAngles, i: int, j: int) -> JointAngles:
    """Frames ``i:j`` of ``a`` (views)."""
    return JointAngles(*(getattr(a, n)[i:j] for n in _ANGLE_FIELDS))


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
    """The first 15 fields of :class:`RulaScores` (upper arm ... score B) into ``out`` (15, T) and
    the posture code the muscle use is counted on into ``code`` (-1 where not computable)."""
    T = len(a)
    ua_l = _upper_arm(a.upper_arm_flexion_left, a.upper_arm_abduction_left, shoulder_raised, arm_supported)
    ua_r = _upper_arm(a.upper_arm_flexion_right, a.upper_arm_abduction_right, shoulder_raised, arm_supported)
    la_l, la_r = _lower_arm(a.elbow_flexion_left), _lower_arm(a.elbow_flexion_right)
    w_l = a.wrist_flexion_left if w_over is None else w_over
    w_r = a.wrist_flexion_right if w_over is None else w_over
    wr_l, wr_r = _rula_wrist(w_l), _rula_wrist(w_r)  # 1 for NaN: no wrist angle is a neutral wrist
    neck = _rula_neck(a.neck_flexion, a.neck_lateral_bend, a.neck_twist)
    trunk = (
        _trunk_band(a.trunk_flexion) + (np.abs(a.trunk_twist) > TWIST_DEG) + (np.abs(a.trunk_lateral_bend) > TWIST_DEG)
    )
    legs = np.full(T, 1 if legs_supported else 2)
    twist = np.full(T, wrist_twist)
    ok_l = _ok(a.upper_arm_flexion_left, a.elbow_flexion_left)
    ok_r = _ok(a.upper_arm_flexion_right, a.elbow_flexion_right)
    ok_b = _ok(a.neck_flexion, a.neck_lateral_bend, a.trunk_flexion, a.trunk_lateral_bend, a.trunk_twist)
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
    arm = (*_sided(worse_right, ua_l, ua_r), *_sided(worse_right, la_l, la_r), *_sided(worse_right, wr_l, wr_r))
    np.copyto(code, np.where(ok_a & ok_b, ((sa * 16 + sb) * 16 + arm[0]) * 16 + trunk_c, -1))
    oks = (*(ok_a, ok_l, ok_r) * 3, ok_a, ok_b, ok_b, ok_b, ok_a, ok_b)
    _write_scored(out, (*arm, twist, neck_c, trunk_c, legs, sa, sb), oks)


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
    """
    a = _check_angles(angles)
    T = len(a)
    st = _stamps(stamps, T)
    if coupling not in (0, 1, 2, 3):
        raise InputError(f"Expected coupling 0-3, got {coupling!r}.")
    load_kg = _load(load_kg)
    load = (0 if load_kg < 5 else (1 if load_kg <= 10 else 2)) + int(bool(shock))
    act_over = None if activity is None else _override(activity, "activity", T, 3)
    out = np.empty((len(fields(RebaScores)), T), dtype=np.int64)
    code = np.empty(T, dtype=np.int64)
    for i, j in _blocks(T):
        _reba_parts(_frames(a, i, j), load, coupling, arm_supported, out[:15, i:j], code[i:j])
    if act_over is not None:
        act = act_over
    elif st is not None:
        act = _held_or_repeated(code, st).astype(np.int64)
        act = act + (trailing_span(a.trunk_flexion, st, RAPID_CHANGE_S) > RAPID_CHANGE_DEG)
    else:
        act = np.zeros(T, dtype=np.int64)
    for i, j in _blocks(T):
        sc = out[14, i:j]  # 0 where not computable, else >= 1
        final = sc + act[i:j]
        risk = np.where(final >= 11, 4, np.where(final >= 8, 3, np.where(final >= 4, 2, np.where(final >= 2, 1, 0))))
        _write_scored(out[15:17, i:j], (final, risk), (sc > 0,) * 2)
    return RebaScores(*out)


def _reba_parts(
    a: JointAngles, load: int, coupling: int, arm_supported: bool, out: np.ndarray, code: np.ndarray
) -> None:
    """The first 15 fields of :class:`RebaScores` (trunk ... score C) into ``out`` (15, T) and the
    posture code the activity is counted on into ``code`` (-1 where not computable)."""
    tf = a.trunk_flexion
    trunk = np.where(tf > 60, 4, np.where(tf > 20, 3, np.where(tf < -20, 3, np.where(np.abs(tf) > NEUTRAL_DEG, 2, 1))))
    trunk = trunk + ((np.abs(a.trunk_twist) > TWIST_DEG) | (np.abs(a.trunk_lateral_bend) > TWIST_DEG))
    nf = a.neck_flexion
    neck = np.where((nf > 20) | (nf < -NEUTRAL_DEG), 2, 1)
    neck = neck + ((np.abs(a.neck_twist) > TWIST_DEG) | (np.abs(a.neck_lateral_bend) > TWIST_DEG))
    knee = np.fmax(a.knee_flexion_left, a.knee_flexion_right)
    legs = 1 + np.where(knee > 60, 2, np.where(knee > 30, 1, 0))
    ua_l = _upper_arm(a.upper_arm_flexion_left, a.upper_arm_abduction_left, False, arm_supported)
    ua_r = _upper_arm(a.upper_arm_flexion_right, a.upper_arm_abduction_right, False, arm_supported)
    la_l, la_r = _lower_arm(a.elbow_flexion_left), _lower_arm(a.elbow_flexion_right)
    w_l = np.where(a.wrist_flexion_left > 15, 2, 1)  # NaN compares false: 1
    w_r = np.where(a.wrist_flexion_right > 15, 2, 1)
    ok_a = _ok(tf, a.trunk_twist, a.trunk_lateral_bend, nf, a.neck_lateral_bend) & np.isfinite(knee)
    ok_l = _ok(a.upper_arm_flexion_left, a.elbow_flexion_left)
    ok_r = _ok(a.upper_arm_flexion_right, a.elbow_flexion_right)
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
    arm = (*_sided(worse_right, ua_l, ua_r), *_sided(worse_right, la_l, la_r), *_sided(worse_right, w_l, w_r))
    oks = (ok_a, ok_a, ok_a, *(ok_b, ok_l, ok_r) * 3, ok_a, ok_b, ok_a & ok_b)
    _write_scored(out, (trunk_c, neck_c, legs_c, *arm, sa, sb, sc), oks)


# --- ISO 11226 / EN 1005-4 posture zones -------------------------------------------------------------
#: Zone codes: 1 acceptable, 2 conditionally acceptable (depends on duration), 3 not recommended.
ZONES = {1: "acceptable", 2: "conditional", 3: "not recommended"}


def posture_zones(angles: JointAngles) -> dict[str, np.ndarray]:
    """Per frame, the ISO 11226 / EN 1005-4 zone (1 acceptable, 2 conditional, 3 not recommended;
    0 where not computable) of the trunk, the head and each upper arm.

    Trunk: forward inclination up to 20° acceptable, 20-60° conditional, over 60°, backward
    (beyond :data:`NEUTRAL_DEG`) or a side bend over 10° not recommended. Head (neck flexion
    relative to the trunk): up to 25° acceptable, 25-85° conditional, over 85° or in extension not
    recommended. Upper arm elevation (the larger of flexion and abduction): up to 20° acceptable,
    20-60° conditional, over 60° not recommended.
    """
    a = _check_angles(angles)
    tf, ts = a.trunk_flexion, a.trunk_lateral_bend
    trunk = np.where((tf > 60) | (tf < -NEUTRAL_DEG) | (np.abs(ts) > 10), 3, np.where(tf > 20, 2, 1))
    nf = a.neck_flexion
    head = np.where((nf > 85) | (nf < -NEUTRAL_DEG), 3, np.where(nf > 25, 2, 1))

    def arm(flex: np.ndarray, abd: np.ndarray) -> np.ndarray:
        elev = np.fmax(flex, abd)
        return np.where(np.isfinite(flex), np.where(elev > 60, 3, np.where(elev > 20, 2, 1)), 0)

    return {
        "trunk": np.where(_ok(tf, ts), trunk, 0),
        "head": np.where(np.isfinite(nf), head, 0),
        "upper_arm_left": arm(a.upper_arm_flexion_left, a.upper_arm_abduction_left),
        "upper_arm_right": arm(a.upper_arm_flexion_right, a.upper_arm_abduction_right),
    }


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
        The frames that could be scored. Default ``levels != 0``: RULA's action levels and the ISO
        11226 zones use 0 for "not computable". REBA's risk level 0 is a real level ("negligible",
        final score 1): pass ``scored=reba.final > 0``.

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
    >>> time_in_levels([0, 0, 2, 2], [0.0, 1.0, 2.0, 3.0], scored=[False, True, True, True])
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
    """The seconds of the frames that :func:`time_in_levels` leaves out (same arguments)."""
    _, dur, counted = _frame_seconds(levels, stamps, scored)
    return float(dur[~counted].sum())


def _frame_seconds(levels: Any, stamps: Any, scored: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The levels, each frame's seconds and the scored mask, checked."""
    lv = np.asarray(levels).ravel()
    st = as_float_array(stamps, "stamps").ravel()
    if lv.shape != st.shape:
        raise InputError(f"Expected levels and stamps of the same length, got {lv.shape} and {st.shape}.")
    if st.size and (not np.all(np.isfinite(st)) or np.any(np.diff(st) < 0)):
        raise InputError("Expected finite, non-decreasing stamps.")
    if scored is None:
        counted = lv != 0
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
    """The fields of a score result by name."""
    return {f.name: getattr(scores, f.name) for f in fields(scores)}
