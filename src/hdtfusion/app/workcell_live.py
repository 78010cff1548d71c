"""The workcell in a live session.

The operator's zone per step, intrusion alerts the moment they begin, and the zones for Foxglove's
3D panel.

:class:`WorkcellMonitor` takes each aligned inertial skeleton (in the reference frame) and runs a
:class:`~hdtfusion.workcell.ZoneTracker` on it. It gives:

- on the first frame of an intrusion of a hand or the head into a ``robot`` or ``restricted`` zone,
  a warning line and an ``Item`` of kind ``"marker"`` on stream ``alerts`` (an LSL string marker,
  an MCAP alert, a Foxglove JSON message), in the same call as the frame: the delay is the
  tracker's per-frame time (``benchmarks/run.py --only workcell``);
- every ``step_s`` an ``Item`` of kind ``"indicators"`` on stream ``workcell`` (:data:`NAMES`: the
  zone, how long the operator has been in it, the nearer hand's distance to the nearest robot
  zone, whether an intrusion happened in the step, and the zone's share of time in RULA action
  level 3-4 so far);
- every ``step_s`` an ``Item`` of kind ``"scene"`` on stream ``zones``: each zone's prism as 3D
  outlines in the skeleton's frame, with its RULA 3-4 share, which the Foxglove sink draws.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from ..joints import joint_ids
from ..skeleton import Skeleton
from ..streams import Item
from ..workcell import ZONE_NONE, Workcell, ZoneTracker, floor_basis, unit_up

__all__ = ["NAMES", "WorkcellMonitor"]

log = logging.getLogger(__name__)

#: The columns of ``/hdtfusion/workcell``.
NAMES = ("zone", "dwell_s", "robot_distance_m", "intrusion", "zone_rula_high_share")
_IDS = joint_ids("xsens")


class WorkcellMonitor:
    """Follow the aligned skeleton through the workcell's zones (see the module).

    Parameters
    ----------
    workcell : Workcell
        Its ``frame`` is ``camera`` (the reference skeleton's frame) or that frame's name.
    step_s : float
        Seconds per published step.
    dwell_s : float
        The zones' hysteresis.
    """

    def __init__(self, workcell: Workcell, step_s: float = 1.0, dwell_s: float = 0.5) -> None:
        self.workcell = workcell
        self.tracker = ZoneTracker(workcell, dwell_s=dwell_s)
        self.step_s = float(step_s)
        self._start = math.nan
        self._intruded = False
        self._last_stamp = math.nan
        self._time = np.zeros(len(workcell.zones))
        self._high = np.zeros(len(workcell.zones))
        self._frame_warned = False
        #: The last state (None before the first frame).
        self.state: Any = None
        self.intrusions = 0
        #: The nearer hand's distance to the nearest robot zone at the last step.
        self.robot_distance_m = math.nan

    def push(self, skeleton: Skeleton, *, up: Any = None, rula_level: float | None = None) -> list[Item]:
        """Take one aligned skeleton; return the items it completes.

        Take one aligned skeleton; ``up`` is the vertical in its frame when the workcell gives
        none (the alignment's current estimate of the suit's z axis), ``rula_level`` the latest RULA
        action level (for the zones' shares). Returns the items of this frame.

        Parameters
        ----------
        skeleton : Skeleton
            An aligned skeleton.
        up : array_like, shape (3,), optional
            As above.
        rula_level : float, optional
            The RULA action level now.

        Returns
        -------
        list of Item
            The items it completes.
        """
        if self.workcell.frame not in ("camera", skeleton.frame_id):
            if not self._frame_warned:
                self._frame_warned = True
                log.error(
                    "workcell: the zones are in frame %r but the aligned skeleton is in %r; live sessions place "
                    "zones in the reference skeleton's frame ('camera')",
                    self.workcell.frame,
                    skeleton.frame_id,
                )
            return []
        t = skeleton.stamp
        state = self.tracker.push(skeleton.position_of(_IDS), t, up=up)
        items: list[Item] = []
        for i in state.entered:
            self.intrusions += 1
            z = self.workcell.zones[i]
            text = f"intrusion into {z.name} ({z.kind}): a hand or the head is inside"
            log.warning("workcell alert: %s", text)
            items.append(
                Item("alerts", "marker", t, {"text": text, "zone": float(i), "intrusions": float(self.intrusions)})
            )
        self._intruded |= bool(state.inside)
        if not math.isnan(self._last_stamp) and state.zone >= 0:
            dt = t - self._last_stamp
            self._time[state.zone] += dt
            if rula_level is not None and rula_level >= 3:
                self._high[state.zone] += dt
        self._last_stamp = t
        self.state = state
        if math.isnan(self._start):
            self._start = t
        if t - self._start >= self.step_s:
            self._start = t
            items += self._step(skeleton.frame_id, up)
        return items

    def shares(self) -> np.ndarray:
        """Each zone's share of its time so far in RULA action level 3-4 (NaN: no time yet).

        Returns
        -------
        ndarray
            As above.
        """
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self._time > 0, self._high / self._time, np.nan)

    def _step(self, frame_id: str, up: Any) -> list[Item]:
        s = self.state
        share = float(self.shares()[s.zone]) if s.zone >= 0 else math.nan
        self.robot_distance_m = self.tracker.robot_distance_m()
        values = [float(s.zone), s.dwell_s, self.robot_distance_m, float(self._intruded), share]
        self._intruded = False
        stamp = s.stamp
        return [
            Item("workcell", "indicators", stamp, {"names": list(NAMES), "values": values, "source": "workcell"}),
            Item("zones", "scene", stamp, {"frame_id": frame_id, "zones": self.prisms(up)}),
        ]

    def prisms(self, up: Any = None) -> list[dict]:
        """Return each zone as a prism in the skeletons' frame.

        Each zone as ``{"name", "kind", "bottom": (K, 3), "top": (K, 3), "rula_high_share"}`` in the
        workcell's frame (a zone without a height is drawn 2 m high).

        Parameters
        ----------
        up : array_like, shape (3,), optional
            The vertical in the skeletons' frame.

        Returns
        -------
        list of dict
            As above.
        """
        u = unit_up(self.workcell.up if up is None else up)
        B = floor_basis(u)
        floor = self.tracker.floor_m if math.isfinite(self.tracker.floor_m) else 0.0
        out = []
        for z, share in zip(self.workcell.zones, self.shares().tolist()):
            lo, hi = z.height if z.height is not None else (0.0, 2.0)
            flat = z.polygon[:, :1] * B[0] + z.polygon[:, 1:] * B[1]
            out.append(
                {
                    "name": z.name,
                    "kind": z.kind,
                    "bottom": flat + (floor + lo) * B[2],
                    "top": flat + (floor + hi) * B[2],
                    "rula_high_share": share,
                }
            )
        return out

    def status(self) -> str:
        """Return the zone part of the status line (empty before the first frame).

        Returns
        -------
        str
            As above.
        """
        s = self.state
        if s is None:
            return ""
        name = self.workcell.zones[s.zone].name if s.zone >= 0 else ("outside" if s.zone == ZONE_NONE else "?")
        text = f"zone {name} {s.dwell_s:.0f} s"
        if math.isfinite(self.robot_distance_m):
            text += f", robot {self.robot_distance_m:.2f} m"
        return text + (f", INTRUSIONS {self.intrusions}" if self.intrusions else "")
