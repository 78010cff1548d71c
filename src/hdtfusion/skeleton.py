"""The skeleton value type: joint ids, positions (NaN = unknown), a stamp and a frame."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validation import as_float_array, check_points, check_shape, check_stamp
from .errors import InputError

__all__ = ["Skeleton"]


class Skeleton:
    """One skeleton observation.

    Parameters
    ----------
    ids : array_like of int, shape (N,)
        Joint ids (unique), in the id space of the tracker (see :mod:`hdtfusion.joints`).
    positions : array_like, shape (N, 3)
        Joint positions in metres in ``frame_id``; NaN marks an unknown joint.
    stamp : float
        Time of the observation, float seconds (Unix time for live data).
    frame_id : str
        Name of the frame the positions are expressed in.
    confidences : array_like, shape (N,), optional
        Per-joint confidence (for the Azure Kinect, the levels 0-3 of SPEC §8).
    skeleton_id : int
        Id of the tracked body (for trackers that see several people).

    Examples
    --------
    >>> import hdtfusion as hf
    >>> s = hf.Skeleton([0, 1], [[0, 0, 1], [0, 0.2, 1]], stamp=12.5, frame_id="camera")
    >>> s.position_of([1, 7]).tolist()
    [[0.0, 0.2, 1.0], [nan, nan, nan]]
    """

    __slots__ = ("_index", "confidences", "frame_id", "ids", "positions", "skeleton_id", "stamp")

    def __init__(
        self,
        ids: Any,
        positions: Any,
        stamp: float,
        frame_id: str = "",
        confidences: Any = None,
        skeleton_id: int = 0,
    ) -> None:
        id_arr = np.asarray(ids)
        if id_arr.ndim != 1 or (id_arr.size and not np.issubdtype(id_arr.dtype, np.integer)):
            raise InputError(
                f"Expected `ids` to be a 1-D array of integers, got shape {id_arr.shape} ({id_arr.dtype})."
            )
        id_arr = id_arr.astype(np.int64, copy=False)
        pos = check_points(positions, "positions", allow_nan=True)
        if pos.shape[0] != id_arr.shape[0]:
            raise InputError(f"Expected `positions` to have {id_arr.shape[0]} rows (one per id), got {pos.shape[0]}.")
        if np.unique(id_arr).size != id_arr.size:
            raise InputError(f"Expected `ids` to be unique, got {id_arr.tolist()}.")
        conf = None
        if confidences is not None:
            conf = check_shape(as_float_array(confidences, "confidences"), (id_arr.shape[0],), "confidences")
        self.ids = id_arr
        self.positions = pos
        self.stamp = check_stamp(stamp)
        self.frame_id = str(frame_id)
        self.confidences = conf
        self.skeleton_id = int(skeleton_id)
        self._index: dict[int, int] | None = None

    @classmethod
    def _trusted(
        cls,
        ids: np.ndarray,
        positions: np.ndarray,
        stamp: float,
        frame_id: str = "",
        confidences: np.ndarray | None = None,
        skeleton_id: int = 0,
    ) -> Skeleton:
        """Build from arrays a reader decoded itself (int64 ids, float64 (N, 3) positions): only the
        checks that the data could fail are made (unique ids, finite stamp)."""
        if len(set(ids.tolist())) != ids.shape[0]:
            raise InputError(f"Expected `ids` to be unique, got {ids.tolist()}.")
        return cls._fields(ids, positions, check_stamp(stamp), frame_id, confidences, int(skeleton_id), None)

    @classmethod
    def _fields(cls, ids, positions, stamp, frame_id, confidences, skeleton_id, index) -> Skeleton:
        """Set the fields as given, with no check at all."""
        obj = object.__new__(cls)
        obj.ids, obj.positions, obj.stamp, obj.frame_id = ids, positions, stamp, frame_id
        obj.confidences, obj.skeleton_id, obj._index = confidences, skeleton_id, index
        return obj

    def index_of(self, joint_ids: Any) -> np.ndarray:
        """Row index of each requested id, -1 where the skeleton does not have it."""
        if self._index is None:
            self._index = {int(j): k for k, j in enumerate(self.ids.tolist())}
        get = self._index.get
        return np.array([get(int(j), -1) for j in joint_ids], dtype=np.int64)

    def position_of(self, joint_ids: Any) -> np.ndarray:
        """Positions ``(K, 3)`` of the requested ids, NaN rows for ids the skeleton lacks."""
        idx = self.index_of(joint_ids)
        out = np.full((idx.size, 3), np.nan)
        ok = idx >= 0
        out[ok] = self.positions[idx[ok]]
        return out

    def transformed(self, transform: Any, frame_id: str | None = None) -> Skeleton:
        """A copy with positions mapped by ``transform`` (``p' = R p + t``) into ``frame_id``."""
        pos = transform.apply(self.positions)
        if not isinstance(pos, np.ndarray) or pos.shape != self.positions.shape:
            raise InputError(f"Expected `transform.apply` to return {self.positions.shape} points.")
        # ids, confidences and stamp are this skeleton's, already checked: no second validation
        frame = self.frame_id if frame_id is None else str(frame_id)
        return Skeleton._fields(self.ids, pos, self.stamp, frame, self.confidences, self.skeleton_id, self._index)

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def __repr__(self) -> str:
        known = int(np.isfinite(self.positions).all(axis=1).sum())
        return f"Skeleton(stamp={self.stamp:.6f}, frame_id={self.frame_id!r}, joints={len(self)}, known={known})"
