r"""The zone of the body one frame at a time, as a live session needs it.

:class:`ZoneTracker` applies the rules of :func:`~hdtfusion.workcell.occupancy` causally, with
the same kernels (the raw zone of the pelvis, the parts inside each guarded prism, the nearer
hand's distance to each robot zone). The difference is the one causality forces. A run of raw
labels is confirmed once it has lasted ``dwell_s`` (offline: once it *will have* lasted it), so the
zone changes ``dwell_s`` after the operator crossed the edge, not at the crossing, and before the
first confirmed run the zone is :data:`~hdtfusion.workcell.ZONE_UNKNOWN`. Intrusions have no
hysteresis: the first frame with a hand or the head inside a guarded prism is reported at once.
The robot distance is computed for the last frame when asked (:meth:`ZoneTracker.robot_distance_m`).

The vertical may change from frame to frame (``push(..., up=...)``: a live session passes the
alignment's current estimate). Without a ``floor`` in the workcell, the floor is the 2nd
percentile of the lowest foot over the last ``floor_window`` frames, as offline over the whole
series.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import as_float_array, check_positive, check_stamp
from ..errors import ConfigError, InputError
from ..joints import JOINT_SETS, joint_ids
from .occupancy import (
    ZONE_UNKNOWN,
    floor_height,
    gather,
    hand_distance,
    inside_parts,
    joint_columns,
    joint_points,
    raw_zones,
)
from .zones import Workcell, floor_basis, inside_xy, unit_up

__all__ = ["TrackerState", "ZoneTracker"]


@dataclass(frozen=True)
class TrackerState:
    """What :meth:`ZoneTracker.push` knows after a frame.

    Attributes
    ----------
    stamp : float
    zone : int
        The confirmed zone (index into ``workcell.zones``; ``ZONE_NONE``, ``ZONE_UNKNOWN``).
    raw_zone : int
        The zone of this frame alone.
    dwell_s : float
        Seconds since the confirmed zone's run began.
    inside : tuple of int
        The guarded zones a hand or the head is inside in this frame.
    entered : tuple of int
        Of those, the ones it was not inside in the previous frame: an intrusion begins.
    """

    stamp: float
    zone: int
    raw_zone: int
    dwell_s: float
    inside: tuple[int, ...]
    entered: tuple[int, ...]


class ZoneTracker:
    """Causal occupancy of one skeleton stream (see the module).

    Parameters
    ----------
    workcell : Workcell
    system : {"xsens", "kinect"}
    ids : array_like of int, optional
        The joint id of each column of the positions pushed (default: the system's ids in order).
    dwell_s : float
        Hysteresis, as for :func:`~hdtfusion.workcell.occupancy`.
    floor_window : int
        Frames over which the floor is estimated when the workcell gives none.
    """

    def __init__(
        self,
        workcell: Workcell,
        *,
        system: str = "xsens",
        ids: Any = None,
        dwell_s: float = 0.5,
        floor_window: int = 600,
    ) -> None:
        if not isinstance(workcell, Workcell):
            raise InputError(f"Expected a Workcell, got {type(workcell).__name__}.")
        if not isinstance(system, str) or system not in JOINT_SETS:
            raise InputError(f"Unknown joint system {system!r}; expected one of {sorted(JOINT_SETS)}.")
        if isinstance(dwell_s, bool) or not isinstance(dwell_s, (int, float)):
            raise InputError(f"Expected `dwell_s` to be a finite number >= 0, got {dwell_s!r}.")
        self.workcell, self.system = workcell, system
        self.dwell_s = check_positive(dwell_s, "dwell_s", allow_zero=True)
        cols = joint_ids(system) if ids is None else np.asarray(ids)
        self._n = cols.size
        self._roles = [(r, c) for r in ("pelvis", "hands", "head") for c in joint_columns(cols, system, r)]
        self._feet: tuple[int, ...] = ()
        if workcell.floor is None and any(z.height is not None for z in workcell.zones):
            self._feet = joint_columns(cols, system, "feet")
        self._lowest: deque[float] = deque(maxlen=int(floor_window))
        self._guarded = [i for i, z in enumerate(workcell.zones) if z.guarded or z.kind == "robot"]
        self._cur, self._since = ZONE_UNKNOWN, math.nan
        self._cand: int | None = None
        self._cand_since = math.nan
        self._last_stamp = math.nan
        self._dt = 0.0
        self._was_inside: set[int] = set()
        self._hands: list = []
        self._up_key: tuple | None = None
        self._u = self._B = np.eye(3)
        #: The floor's height along the vertical used for the last frame (NaN before one is known).
        self.floor_m = workcell.floor if workcell.floor is not None else math.nan

    def push(self, positions: Any, stamp: float, *, up: Any = None) -> TrackerState:
        """Take one frame ``(J, 3)`` (in the workcell's frame) at ``stamp``.

        ``up`` overrides the workcell's vertical for this frame (one of the two is needed).

        Parameters
        ----------
        positions : array_like, shape (J, 3)
            The frame's joints, in the workcell's frame.
        stamp : float
            Seconds.
        up : array_like, shape (3,), optional
            As above.

        Returns
        -------
        TrackerState
            The zone now, the raw zone, the dwell, the zones the body is in and has entered.
        """
        P = as_float_array(positions, "positions")
        if P.shape != (self._n, 3):
            raise InputError(f"Expected `positions` of shape ({self._n}, 3), got {P.shape}.")
        t = check_stamp(stamp)
        if t < self._last_stamp:
            raise InputError(f"Expected non-decreasing stamps; {t!r} is before {self._last_stamp!r}.")
        if up is None and self.workcell.up is None:
            raise ConfigError("the vertical is not known: set workcell.up or pass up= (the aligned suit's z axis)")
        u, basis = self._basis(self.workcell.up if up is None else up)
        pts = joint_points(P[None], [c for _, c in self._roles], basis)
        floor = self.floor_m = self._floor(P, u)
        raw = int(raw_zones(pts[0][0], pts[0][1], self.workcell)[0])
        if not math.isnan(self._last_stamp):
            self._dt = t - self._last_stamp
        self._last_stamp = t
        zone = self._confirm(raw, t)
        hands = [(x, y, h - floor) for (r, _), (x, y, h) in zip(self._roles, pts) if r == "hands"]
        head = [(x, y, h - floor) for (r, _), (x, y, h) in zip(self._roles, pts) if r == "head"]
        self._hands = hands
        inside = []
        for i in self._guarded:
            z = self.workcell.zones[i]
            if z.guarded and any(bool(m[0]) for m in inside_parts(z, hands + head)[1]):
                inside.append(i)
        entered = tuple(i for i in inside if i not in self._was_inside)
        self._was_inside = set(inside)
        dwell = t - self._since if not math.isnan(self._since) else 0.0
        return TrackerState(t, zone, raw, dwell, tuple(inside), entered)

    def robot_distance_m(self) -> float:
        """Return the nearer hand's signed distance (m) to the nearest robot zone.

        The nearer hand's signed distance (m) to the nearest robot zone in the last frame (NaN: no
        frame yet, no robot zone, no hand known). Computed when asked: a live session publishes it
        once a step, while the intrusions are tested on every frame.

        Returns
        -------
        float
            As above.
        """
        nearest = math.inf
        for i in self.workcell.robots:
            z = self.workcell.zones[i]
            floor_in = [inside_xy(x, y, z) for x, y, _ in self._hands]
            d = float(hand_distance(z, self._hands, floor_in)[0]) if self._hands else math.nan
            nearest = min(nearest, d) if math.isfinite(d) else nearest
        return nearest if math.isfinite(nearest) else math.nan

    def _basis(self, up: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the unit vertical and the floor basis, recomputed only when the vertical changes."""
        key = tuple(np.asarray(up, dtype=np.float64).ravel().tolist()) if up is not None else None
        if key != self._up_key:
            u = unit_up(up)
            self._up_key, self._u, self._B = key, u, floor_basis(u)
        return self._u, self._B

    def _confirm(self, raw: int, t: float) -> int:
        """Apply the dwell hysteresis to a raw zone, causally.

        The hysteresis, causally: a raw run becomes the zone once it has lasted ``dwell_s``
        (its first frame to this one, plus one frame interval, as offline).
        """
        if raw != self._cand:
            self._cand, self._cand_since = raw, t
        if self._cand != self._cur and t + self._dt - self._cand_since >= self.dwell_s:
            self._cur, self._since = raw, self._cand_since
        return self._cur

    def _floor(self, P: np.ndarray, u: np.ndarray) -> float:
        if self.workcell.floor is not None:
            return self.workcell.floor
        if not self._feet:
            return 0.0
        feet = gather(P[None], self._feet).reshape(len(self._feet), 3) @ u
        if np.isfinite(feet).any():
            self._lowest.append(float(np.nanmin(feet)))
        return floor_height(np.array(self._lowest)) if self._lowest else math.nan
