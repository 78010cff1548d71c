"""Joint angles of a skeleton series (the definitions are in :mod:`hdtfusion.ergonomics`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .._validation import as_float_array, beyond_coordinates, first_beyond
from ..errors import InputError
from ..joints import JOINT_SETS, joint_ids
from ._common import blocks

__all__ = ["JointAngles", "joint_angles"]

# the joints the angles use, by name in each system's own naming: pelvis, neck base, head, shoulders,
# elbows, wrists, hips, knees, ankles, (hand tips, ears) as (left, right)
_JOINT_NAMES: dict[str, dict[str, Any]] = {
    "xsens": {
        "pelvis": "Pelvis",
        "neck": "Neck",
        "head": "Head",
        "shoulder": ("LeftUpperArm", "RightUpperArm"),  # a segment's origin is its proximal joint
        "elbow": ("LeftForeArm", "RightForeArm"),
        "wrist": ("LeftHand", "RightHand"),
        "hip": ("LeftUpperLeg", "RightUpperLeg"),
        "knee": ("LeftLowerLeg", "RightLowerLeg"),
        "ankle": ("LeftFoot", "RightFoot"),
    },
    "kinect": {
        "pelvis": "PELVIS",
        "neck": "NECK",
        "head": "HEAD",
        "shoulder": ("SHOULDER_LEFT", "SHOULDER_RIGHT"),
        "elbow": ("ELBOW_LEFT", "ELBOW_RIGHT"),
        "wrist": ("WRIST_LEFT", "WRIST_RIGHT"),
        "hip": ("HIP_LEFT", "HIP_RIGHT"),
        "knee": ("KNEE_LEFT", "KNEE_RIGHT"),
        "ankle": ("ANKLE_LEFT", "ANKLE_RIGHT"),
        "handtip": ("HANDTIP_LEFT", "HANDTIP_RIGHT"),
        "ear": ("EAR_LEFT", "EAR_RIGHT"),
    },
}


def _ids_of(system: str, names: dict[str, Any]) -> dict[str, Any]:
    """Return the joint ids of ``names`` (a name or a (left, right) pair each) in ``system``'s id space."""
    by_name = {n: i for i, n in JOINT_SETS[system].items()}
    return {k: tuple(by_name[n] for n in v) if isinstance(v, tuple) else by_name[v] for k, v in names.items()}


#: The ids of the joints the angles use, by role, in each system.
_JOINTS: dict[str, dict[str, Any]] = {s: _ids_of(s, names) for s, names in _JOINT_NAMES.items()}

_DEFAULT_IDS = {s: joint_ids(s) for s in ("xsens", "kinect")}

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
        """Return the number of frames."""
        return int(self.trunk_flexion.shape[0])

    def as_dict(self) -> dict[str, np.ndarray]:
        """Return the angles by name.

        Returns
        -------
        dict of str to ndarray
            Every angle series, degrees, by field name.
        """
        return {f.name: getattr(self, f.name) for f in fields(self)}


_ANGLE_FIELDS = tuple(f.name for f in fields(JointAngles))


def joint_angles(
    positions: Any, system: str | None = None, *, ids: Any = None, up: Any = (0.0, 0.0, 1.0)
) -> JointAngles:
    """Joint angles of a skeleton series (see the module for the definitions).

    Parameters
    ----------
    positions : SkeletonSeries or array_like, shape (T, N, 3) or (N, 3)
        Joint positions in metres (NaN = missing; an infinity or a coordinate beyond ±1e100 m
        is an ``InputError``). A :class:`~hdtfusion.SkeletonSeries` brings its joint ids and
        system with it.
    system : {"xsens", "kinect"}
        Whose joint ids: MVN segment ids 1-23 or Azure Kinect joints 0-31 (required with arrays).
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
    from ..series import series_arrays

    positions, system, ids, _ = series_arrays(positions, system, ids)
    if not isinstance(system, str) or system not in _JOINTS:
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
    spans = blocks(T)
    if len(spans) == 1:
        return JointAngles(*_angles_block(P, cols, u, J))
    # a long series in blocks that stay in the processor's cache (88-125 ms for the demo's 230,400
    # frames, against 156-166 ms in one pass)
    out = [np.empty(T) for _ in _ANGLE_FIELDS]
    for i, j in spans:
        for row, v in zip(out, _angles_block(P[i:j], cols, u, J)):
            row[i:j] = v
    return JointAngles(*out)


def _angles_block(P: np.ndarray, cols: dict[int, int], u: np.ndarray, J: dict[str, Any]) -> tuple[np.ndarray, ...]:
    """Return the 16 angles (field order of :class:`JointAngles`) of the frames ``P`` (T, N, 3).

    ``cols`` gives the column of each joint id the angles use (-1 where absent).
    """
    T = P.shape[0]
    # (K, 3, T): each joint's components contiguous, one strided copy per joint (faster on long
    # series than a gather and a transpose); NaN for absent joints
    Gt = np.empty((len(cols), 3, T))
    for k, c in enumerate(cols.values()):
        Gt[k] = P[:, c, :].T if c >= 0 else np.nan
    if beyond_coordinates(Gt):
        raise InputError(f"Expected finite positions (NaN marks a missing joint), got {first_beyond(Gt)[1]}.")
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
    """Convert ``angle`` to degrees where it is defined, NaN elsewhere.

    ``angle`` (radians, a new array: changed in place) in degrees where ``sq`` (the squared
    length behind it) is not zero, else NaN.
    """
    np.degrees(angle, out=angle)
    angle[sq <= _TINY] = np.nan
    return angle


def _in_and_out(f: np.ndarray, u: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectors' (f, u, side) components.

    The angle from ``u`` towards ``f`` in the (u, f) plane and the angle out of that plane (degrees, 0
    for a vector square to the plane); NaN for a zero vector.
    """
    with np.errstate(over="ignore"):  # a huge vector's square is inf: still not zero, as wanted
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


def check_angles(angles: Any) -> JointAngles:
    if not isinstance(angles, JointAngles):
        raise InputError(f"Expected hdtfusion.ergonomics.JointAngles, got {type(angles).__name__}.")
    shape = np.shape(angles.trunk_flexion)
    for name in _ANGLE_FIELDS:
        v = getattr(angles, name)
        if not isinstance(v, np.ndarray) or v.ndim != 1 or v.shape != shape or v.dtype.kind != "f":
            got = f"{type(v).__name__} of shape {np.shape(v)}"
            raise InputError(f"Expected JointAngles.{name} as a float array of shape {shape}, got {got}.")
    return angles


def frames_of(a: JointAngles, i: int, j: int) -> JointAngles:
    """Frames ``i:j`` of ``a`` (views)."""
    return JointAngles(*(getattr(a, n)[i:j] for n in _ANGLE_FIELDS))
