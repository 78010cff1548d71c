r"""Where the operator is: the zone per frame, visits, intrusions and robot distances.

**Zone per frame.** The body's floor point is the pelvis projected on the floor
(:mod:`hdtfusion.workcell.zones`); its raw zone is the first listed zone whose polygon holds it,
:data:`ZONE_NONE` when none does, :data:`ZONE_UNKNOWN` when the pelvis is missing.

**Hysteresis.** The raw labels form runs of equal labels; a run that lasts at least ``dwell_s``
(from its first frame to the first frame after it) is *confirmed*, a shorter one is not. Each
frame takes the label of the confirmed run it belongs to, or of the last confirmed run before it
(before the first confirmed run: the first confirmed one). So the operator enters a zone after
``dwell_s`` inside it and leaves after ``dwell_s`` outside it: a hand-width excursion over a
polygon's edge, or a short dropout of the skeleton, changes nothing. This is the offline rule:
a change is dated at the first frame of the run that confirmed it, not ``dwell_s`` later as a
live monitor must date it. ``dwell_s = 0`` turns it off.

**Visits** are the maximal runs of frames with the same zone (>= 0). A visit lasts from its first
frame's stamp to the stamp of the first frame after it (the last frame of the series counts one
median frame interval), so the visits' durations add up with the time outside to the length of
the series. ``walked_m`` is the path length of the floor point from the end of the previous visit
to a zone that is not a ``walkway`` to the start of this one (NaN for the first): the walk from
station to station, through the aisle.

**Intrusions** are the maximal runs of frames in which a hand or the head lies inside the prism
of a ``robot`` or ``restricted`` zone (signed distance <= 0); a single frame is an intrusion
too, lasting to the next frame's stamp. ``min_distance_m`` is the smallest signed distance over
the run (negative: how deep the part went in). ``robot_distance_m[:, r]`` is the signed distance
of the nearer hand to the ``r``-th robot zone per frame (NaN when neither hand is known).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import as_float_array, beyond_coordinates, first_beyond
from ..errors import ConfigError, InputError
from ..joints import JOINT_SETS, joint_id, joint_ids
from .zones import Workcell, Zone, floor_basis, in_height, inside_xy, prism_distance_xyh, unit_up

__all__ = ["ZONE_NONE", "ZONE_UNKNOWN", "Intrusion", "Occupancy", "Visit", "occupancy"]

#: Zone code of a frame whose floor point lies in no zone.
ZONE_NONE = -1
#: Zone code of a frame without a pelvis (no body, the joint missing).
ZONE_UNKNOWN = -2

#: The joints each role uses, by system: the floor point, the parts that can intrude, the feet
#: that find the floor. (Xsens MVN's hand segment origin is the wrist.)
PARTS = {
    "xsens": {"pelvis": ("Pelvis",), "hands": ("LeftHand", "RightHand"), "head": ("Head",),
              "feet": ("LeftFoot", "RightFoot", "LeftToe", "RightToe")},
    "kinect": {"pelvis": ("PELVIS",), "hands": ("HAND_LEFT", "HAND_RIGHT"), "head": ("HEAD",),
               "feet": ("ANKLE_LEFT", "ANKLE_RIGHT", "FOOT_LEFT", "FOOT_RIGHT")},
}  # fmt: skip


@dataclass(frozen=True)
class Visit:
    """A stay in one zone: ``zone`` indexes ``workcell.zones``; times in the stamps' seconds."""

    zone: int
    start_s: float
    end_s: float
    walked_m: float = math.nan

    @property
    def duration_s(self) -> float:
        """Seconds from start to end."""
        return self.end_s - self.start_s


@dataclass(frozen=True)
class Intrusion:
    """A hand or the head inside a ``robot`` or ``restricted`` zone, from ``start_s`` to ``end_s``."""

    zone: int
    start_s: float
    end_s: float
    min_distance_m: float

    @property
    def duration_s(self) -> float:
        """Seconds from start to end."""
        return self.end_s - self.start_s


@dataclass
class Occupancy:
    """The result of :func:`occupancy` (see the module for the definitions).

    Attributes
    ----------
    workcell : Workcell
    stamps : (T,) seconds
    zone : (T,) int
        Index into ``workcell.zones`` after hysteresis; :data:`ZONE_NONE`, :data:`ZONE_UNKNOWN`.
    raw_zone : (T,) int
        The same before hysteresis.
    floor_xy : (T, 2) metres
        The pelvis on the floor plane (NaN where missing).
    visits : list of Visit
    intrusions : list of Intrusion
    robot_distance_m : (T, R)
        Signed distance of the nearer hand to each robot zone (``workcell.robots``).
    frame_s : (T,) seconds
        How long each frame stands for (to the next frame; the last: the median interval).
    up : (3,) the vertical used; floor : float, the floor's height along it.
    """

    workcell: Workcell
    stamps: np.ndarray
    zone: np.ndarray
    raw_zone: np.ndarray
    floor_xy: np.ndarray
    visits: list[Visit]
    intrusions: list[Intrusion]
    robot_distance_m: np.ndarray
    frame_s: np.ndarray
    up: np.ndarray
    floor: float
    names: list[str] = field(init=False)

    def __post_init__(self) -> None:
        """Name the zones by index."""
        if not isinstance(self.workcell, Workcell):
            raise InputError(f"Expected a Workcell, got {type(self.workcell).__name__}.")
        self.names = [z.name for z in self.workcell.zones]

    def __len__(self) -> int:
        """Return the number of frames."""
        return int(self.stamps.size)

    def time_in(self, zone: int | str) -> float:
        """Seconds spent in a zone (by index or name; ``-1``: outside every zone).

        Parameters
        ----------
        zone : int or str
            The zone's index or name.

        Returns
        -------
        float
            Seconds.
        """
        k = self.workcell.index(zone) if isinstance(zone, str) else int(zone)
        return float(self.frame_s[self.zone == k].sum())

    def zone_at(self, stamps: Any, *, tolerance_s: float = 0.5) -> np.ndarray:
        """Return the zone at other stamps: that of the nearest frame.

        The zone at other stamps: that of the nearest frame, :data:`ZONE_UNKNOWN` when the
        nearest frame is more than ``tolerance_s`` away.

        Parameters
        ----------
        stamps : array_like
            Seconds.
        tolerance_s : float
            The largest time to the nearest frame.

        Returns
        -------
        ndarray of int
            The zone index per stamp.
        """
        t = as_float_array(stamps, "stamps")
        if not len(self):
            return np.full(t.shape, ZONE_UNKNOWN)
        j = nearest(self.stamps, t)
        return np.where(np.abs(self.stamps[j] - t) <= tolerance_s, self.zone[j], ZONE_UNKNOWN)


def nearest(sorted_stamps: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of the nearest of ``sorted_stamps`` (non-empty, non-decreasing) to each of ``t``."""
    j = np.clip(np.searchsorted(sorted_stamps, t), 1, max(sorted_stamps.size - 1, 1))
    j = np.minimum(j, sorted_stamps.size - 1)
    prev = np.maximum(j - 1, 0)
    return np.where(np.abs(t - sorted_stamps[prev]) <= np.abs(sorted_stamps[j] - t), prev, j)


def occupancy(
    positions: Any,
    stamps: Any = None,
    workcell: Workcell | None = None,
    *,
    system: str | None = None,
    ids: Any = None,
    dwell_s: float = 0.5,
    up: Any = None,
) -> Occupancy:
    """Return the zone of the body per frame, its visits, intrusions and robot distances.

    Parameters
    ----------
    positions : SkeletonSeries or array_like, shape (T, J, 3)
        A skeleton series in the workcell's frame, metres (NaN: joint missing; an infinity or a
        coordinate beyond ±1e100 m in a joint it reads is an ``InputError``). A
        :class:`~hdtfusion.SkeletonSeries` brings its stamps, joint ids and system:
        ``occupancy(series, workcell)``.
    stamps : array_like, shape (T,)
        Non-decreasing seconds (with arrays).
    workcell : Workcell
    system : {"xsens", "kinect"}
        Whose joint ids the columns are (required with arrays).
    ids : array_like of int, shape (J,), optional
        The joint id of each column (default: all the system's ids in order).
    dwell_s : float
        Hysteresis (see the module); 0 turns it off.
    up : (3,) array_like, optional
        The vertical in the workcell's frame; default ``workcell.up``. One of the two is needed: for
        an aligned skeleton it is the inertial suit's z axis in the reference frame.

    Returns
    -------
    Occupancy

    Examples
    --------
    >>> import numpy as np
    >>> from hdtfusion.workcell import Workcell, Zone, occupancy
    >>> cell = Workcell((Zone("bench", "station", [[0, 0], [1, 0], [1, 1], [0, 1]]),), up=[0, 0, 1])
    >>> p = np.zeros((3, 23, 3)); p[:, 0] = [[0.5, 0.5, 1.0], [0.5, 0.6, 1.0], [2.0, 2.0, 1.0]]
    >>> occupancy(p, [0.0, 1.0, 2.0], cell, system="xsens", dwell_s=0).zone.tolist()
    [0, 0, -1]
    """
    from ..series import SkeletonSeries, series_arrays

    if isinstance(positions, SkeletonSeries):
        if workcell is None and isinstance(stamps, Workcell):  # occupancy(series, workcell)
            stamps, workcell = None, stamps
        if stamps is not None:
            raise InputError("A SkeletonSeries brings its own stamps: pass `stamps` only with arrays.")
        positions, system, ids, stamps = series_arrays(positions, system, ids)
    if not isinstance(workcell, Workcell):
        raise InputError(f"Expected a Workcell, got {type(workcell).__name__}.")
    if system is None:
        raise InputError("Expected `system` ('xsens' or 'kinect') with arrays of positions.")
    P, t, cols = _check_series(positions, stamps, system, ids)
    try:
        dwell = float(dwell_s)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"Expected `dwell_s` to be a number of seconds, got {dwell_s!r}.") from None
    if not (math.isfinite(dwell) and dwell >= 0):
        raise InputError(f"Expected `dwell_s` to be a finite number >= 0, got {dwell_s!r}.")
    if up is None and workcell.up is None:
        raise ConfigError("the vertical is not known: set workcell.up or pass up= (the aligned suit's z axis)")
    u = unit_up(workcell.up if up is None else up)
    basis = floor_basis(u)
    guarded = [i for i, z in enumerate(workcell.zones) if z.guarded]
    needs_height = any(z.height is not None for z in workcell.zones)
    need = ("pelvis", "hands", "head") if guarded or workcell.robots else ("pelvis",)
    part_cols = {role: joint_columns(cols, system, role) for role in need}
    floor = workcell.floor if workcell.floor is not None else (_floor(P, cols, system, u) if needs_height else 0.0)

    roles = [(role, c) for role in need for c in part_cols[role]]
    pts = joint_points(P, [c for _, c in roles], basis)  # per joint: contiguous (a, b, height along up)
    frame_s = frame_seconds(t)
    a, b, _ = pts[0]
    pelvis = np.stack([a, b], axis=1)
    raw = raw_zones(a, b, workcell)
    zone = _hysteresis(raw, t, frame_s, dwell)
    visits = _visits(zone, t, frame_s, pelvis, [z.kind for z in workcell.zones])

    intrusions: list[Intrusion] = []
    robot_d = np.full((len(t), len(workcell.robots)), np.nan)
    if need != ("pelvis",):
        hands = [(x, y, h - floor) for (role, _), (x, y, h) in zip(roles, pts) if role == "hands"]
        head = [(x, y, h - floor) for (role, _), (x, y, h) in zip(roles, pts) if role == "head"]
        for i, z in enumerate(workcell.zones):
            if z.guarded or z.kind == "robot":
                robot = workcell.robots.index(i) if z.kind == "robot" else None
                intrusions += _guard(i, z, hands, head, t, frame_s, robot_d, robot)
        intrusions.sort(key=lambda x: (x.start_s, x.zone))
    return Occupancy(workcell, t, zone, raw, pelvis, visits, intrusions, robot_d, frame_s, u, float(floor))


# --- steps ----------------------------------------------------------------------------------------
def _check_series(positions: Any, stamps: Any, system: str, ids: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(system, str) or system not in JOINT_SETS:
        raise InputError(f"Unknown joint system {system!r}; expected one of {sorted(JOINT_SETS)}.")
    P = as_float_array(positions, "positions")
    if P.ndim != 3 or P.shape[2] != 3:
        raise InputError(f"Expected `positions` of shape (T, J, 3), got {P.shape}.")
    t = as_float_array(stamps, "stamps")
    if t.shape != (P.shape[0],):
        raise InputError(f"Expected `stamps` of shape ({P.shape[0]},) to match the positions, got {t.shape}.")
    if not np.isfinite(t).all():
        raise InputError(f"Expected finite `stamps`, found {int((~np.isfinite(t)).sum())} non-finite.")
    if t.size > 1 and (np.diff(t) < 0).any():
        k = int(np.flatnonzero(np.diff(t) < 0)[0])
        raise InputError(f"Expected non-decreasing `stamps`; stamp {k + 1} ({t[k + 1]!r}) is before stamp {k}.")
    default = joint_ids(system)
    cols = default if ids is None else np.asarray(ids)
    if cols.shape != (P.shape[1],):
        raise InputError(f"Expected {P.shape[1]} joint ids, got shape {cols.shape}.")
    return P, t, cols


def joint_points(P: np.ndarray, cols: list[int], basis: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Return the joints ``cols`` of ``P`` in floor coordinates and height, each as three contiguous arrays.

    The joints are gathered once (one ``take`` over the frames) and each is turned into the floor
    frame by one matrix product whose result is component-major, so the geometry that follows reads
    contiguous memory. An infinite or absurd coordinate is refused here (:func:`gather`).
    """
    Q = gather(P, cols)
    out = []
    for p in range(len(cols)):
        abh = basis @ Q[:, 3 * p : 3 * p + 3].T  # (3, T), C-contiguous rows
        out.append((abh[0], abh[1], abh[2]))
    return out


def gather(P: np.ndarray, cols: list[int] | tuple[int, ...]) -> np.ndarray:
    """Return the joints ``cols`` of ``P (T, J, 3)`` as ``(T, 3 len(cols))``, checked.

    A coordinate that is infinite or beyond ±:data:`~hdtfusion._validation.MAX_COORDINATE` is an
    ``InputError`` naming its column (NaN is a missing joint, allowed), as a :class:`Skeleton`
    refuses it: only the joints the workcell reads are looked at.
    """
    T = P.shape[0]
    flat = [3 * c + k for c in cols for k in range(3)]
    Q = np.take(P.reshape(T, 3 * P.shape[1]), flat, axis=1)
    if beyond_coordinates(Q):
        (k, _), what = first_beyond(Q.T)  # the first column that holds one
        raise InputError(
            f"Expected `positions` to hold finite values or NaN (missing), found {what} in column {cols[k // 3]}."
        )
    return Q


def _guard(
    i: int,
    zone: Zone,
    hands: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    head: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    t: np.ndarray,
    frame_s: np.ndarray,
    robot_d: np.ndarray,
    robot: int | None,
) -> list[Intrusion]:
    """Return the intrusions into a guarded zone, and the nearer hand's distance to it.

    The intrusions into zone ``i`` (when it is guarded), and the nearer hand's signed distance to
    it into ``robot_d[:, robot]`` (when it is a robot zone).
    """
    floor_in, inside = inside_parts(zone, hands + head)
    if robot is not None:
        robot_d[:, robot] = hand_distance(zone, hands, floor_in[: len(hands)])
    if not zone.guarded:
        return []
    any_in = np.logical_or.reduce(inside)
    if not any_in.any():
        return []
    k = np.flatnonzero(any_in)
    depth = np.full(t.size, np.inf)
    depth[k] = nanmin_last(np.stack([prism_distance_xyh(x[k], y[k], h[k], zone) for x, y, h in hands + head], axis=-1))
    return _intrusions(i, depth, t, frame_s)


def inside_parts(
    zone: Zone, parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per body part (floor coordinates and height): inside the zone's polygon, and inside its prism."""
    floor_in = [inside_xy(x, y, zone) for x, y, _ in parts]
    return floor_in, [f & in_height(h, zone) for f, (_, _, h) in zip(floor_in, parts)]


def hand_distance(
    zone: Zone, hands: list[tuple[np.ndarray, np.ndarray, np.ndarray]], floor_in: list[np.ndarray]
) -> np.ndarray:
    """Return the signed distance of the nearer hand to the zone's prism (NaN when no hand is known)."""
    d = [prism_distance_xyh(x, y, h, zone, f) for (x, y, h), f in zip(hands, floor_in)]
    return nanmin_last(np.stack(d, axis=-1))


def floor_height(lowest_foot: np.ndarray) -> float:
    """Return the floor's height along the vertical.

    The 2nd percentile of the lowest foot joint's height over the frames (robust to the few frames in
    which both feet are off the floor).
    """
    if not np.isfinite(lowest_foot).any():
        raise InputError("Cannot find the floor: no foot joint is known; set workcell.floor.")
    return float(np.nanpercentile(lowest_foot, 2))


def joint_columns(cols: np.ndarray, system: str, role: str) -> tuple[int, ...]:
    out = []
    for name in PARTS[system][role]:
        hit = np.flatnonzero(cols == joint_id(system, name))
        if not hit.size:
            raise InputError(
                f"The skeleton has no {system} joint {name} (id {joint_id(system, name)}), needed for the {role}."
            )
        out.append(int(hit[0]))
    return tuple(out)


def _floor(P: np.ndarray, cols: np.ndarray, system: str, u: np.ndarray) -> float:
    """Return the floor's height along ``u``: the 2nd percentile over frames of the lowest foot joint."""
    try:
        feet = joint_columns(cols, system, "feet")
    except InputError:
        feet = ()
    h = gather(P, feet).reshape(P.shape[0], len(feet), 3) @ u if feet else np.full((1, 1), np.nan)
    return floor_height(nanmin_last(h))


def frame_seconds(t: np.ndarray) -> np.ndarray:
    """How long each frame stands for: to the next frame's stamp; the last, the median interval."""
    if t.size == 0:
        return np.zeros(0)
    d = np.diff(t)
    last = float(np.median(d)) if d.size else 0.0
    return np.r_[d, last]


def raw_zones(a: np.ndarray, b: np.ndarray, workcell: Workcell) -> np.ndarray:
    """Return the first listed zone holding each floor point, :data:`ZONE_NONE`, or :data:`ZONE_UNKNOWN`."""
    raw = np.full(a.size, ZONE_NONE, dtype=np.int64)
    for i in reversed(range(len(workcell.zones))):  # the first listed is written last: it wins
        raw[inside_xy(a, b, workcell.zones[i])] = i
    raw[np.isnan(a) | np.isnan(b)] = ZONE_UNKNOWN
    return raw


def _runs(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) index of each run of equal labels."""
    if labels.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    return starts, np.r_[starts[1:], labels.size]


def _hysteresis(raw: np.ndarray, t: np.ndarray, frame_s: np.ndarray, dwell_s: float) -> np.ndarray:
    starts, ends = _runs(raw)
    if not starts.size:
        return raw.copy()
    lasting = t[ends - 1] + frame_s[ends - 1] - t[starts]
    confirmed = lasting >= dwell_s
    if not confirmed.any():
        return raw.copy()
    k = np.where(confirmed, np.arange(starts.size), -1)
    k = np.maximum.accumulate(k)
    k[k < 0] = int(np.flatnonzero(confirmed)[0])
    return np.repeat(raw[starts][k], ends - starts)


def _visits(zone: np.ndarray, t: np.ndarray, frame_s: np.ndarray, xy: np.ndarray, kinds: list[str]) -> list[Visit]:
    starts, ends = _runs(zone)
    step = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    path = np.r_[0.0, np.cumsum(np.nan_to_num(step))]
    out: list[Visit] = []
    prev_end = -1  # the last frame of the last visit to a zone that is not a walkway
    for a, b in zip(starts.tolist(), ends.tolist()):
        z = int(zone[a])
        if z < 0:
            continue
        walked = float(path[a] - path[prev_end]) if prev_end >= 0 else math.nan
        out.append(Visit(z, float(t[a]), float(t[b - 1] + frame_s[b - 1]), walked))
        if kinds[z] != "walkway":
            prev_end = b - 1
    return out


def _intrusions(zone: int, d: np.ndarray, t: np.ndarray, frame_s: np.ndarray) -> list[Intrusion]:
    inside = d <= 0
    if not inside.any():
        return []
    starts, ends = _runs(inside)
    keep = inside[starts]
    starts, ends = starts[keep], ends[keep]
    depth = np.minimum.reduceat(np.where(inside, d, np.inf), starts)
    return [
        Intrusion(zone, float(t[a]), float(t[b - 1] + frame_s[b - 1]), float(m))
        for a, b, m in zip(starts.tolist(), ends.tolist(), depth.tolist())
    ]


def nanmin_last(d: np.ndarray) -> np.ndarray:
    """Minimum over the last axis, NaN where every value is NaN (without numpy's warning)."""
    filled = np.where(np.isnan(d), np.inf, d).min(axis=-1)
    return np.where(np.isinf(filled) & np.isnan(d).all(axis=-1), np.nan, filled)
