"""The skeleton value type: joint ids, positions (NaN = unknown), a stamp and a frame."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validation import as_array, as_float_array, check_points, check_shape, check_stamp
from .errors import InputError
from .joints import JOINT_SETS

__all__ = ["Skeleton", "skeleton_stream"]


class Skeleton:
    """One skeleton observation.

    Parameters
    ----------
    ids : array_like of int, shape (N,)
        Joint ids (unique), in the id space of the tracker (see :mod:`hdtfusion.joints`).
    positions : array_like, shape (N, 3)
        Joint positions in metres in ``frame_id``; NaN marks an unknown joint. Infinities and
        values beyond ±1e100 are refused (their squares would overflow the alignment's sums).
    stamp : float
        Time of the observation, float seconds (Unix time for live data).
    frame_id : str
        Name of the frame the positions are expressed in.
    confidences : array_like, shape (N,), optional
        Per-joint confidence (for the Azure Kinect, the levels 0-3 of docs/joints.md).
    skeleton_id : int
        Id of the tracked body (for trackers that see several people).
    system : str, optional
        The joint system the ids belong to (``"kinect"``, ``"xsens"`` or one registered with
        :func:`hdtfusion.joints.register_joint_system`), set by whoever builds the skeleton: the
        readers, the live sources and the simulator do. None: not said (a foreign recording);
        :func:`hdtfusion.joints.system_of` then guesses from the ids.
    check : bool
        Validate everything (the default). ``check=False`` is the fast path for arrays a reader
        decoded itself: ``ids`` must already be int64 ``(N,)`` and ``positions`` float64 ``(N, 3)``;
        only what decoded data can still get wrong is checked (repeated ids, a non-finite stamp).

    Notes
    -----
    A skeleton is a value: its fields cannot be reassigned (build a new one, e.g. with
    :meth:`transformed`), and its arrays are not to be modified in place.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> s = hf.Skeleton([0, 1], [[0, 0, 1], [0, 0.2, 1]], stamp=12.5, frame_id="camera")
    >>> s.position_of([1, 7]).tolist()
    [[0.0, 0.2, 1.0], [nan, nan, nan]]
    """

    __slots__ = ("_index", "confidences", "frame_id", "ids", "positions", "skeleton_id", "stamp", "system")
    ids: np.ndarray
    positions: np.ndarray
    stamp: float
    frame_id: str
    confidences: np.ndarray | None
    skeleton_id: int
    system: str | None
    _index: dict[int, int] | None

    def __init__(
        self,
        ids: Any,
        positions: Any,
        stamp: float,
        frame_id: str = "",
        confidences: Any = None,
        skeleton_id: int = 0,
        *,
        system: str | None = None,
        check: bool = True,
    ) -> None:
        if system is not None and (not isinstance(system, str) or system not in JOINT_SETS):
            raise InputError(f"Unknown joint system {system!r}; expected None or one of {sorted(JOINT_SETS)}.")
        if not check:
            if len(set(ids.tolist())) != ids.shape[0]:
                raise InputError(f"Expected `ids` to be unique, got {ids.tolist()}.")
            fields = (ids, positions, check_stamp(stamp), str(frame_id), confidences, int(skeleton_id), system)
            _set_fields(self, *fields, None)
            return
        id_arr = as_array(ids, "ids")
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
        if system is not None:
            known = JOINT_SETS[system]
            unknown = [j for j in id_arr.tolist() if j not in known]
            if unknown:
                raise InputError(f"Unknown {system} joint id(s) {unknown[:5]}; expected ids of {system}'s joints.")
        conf = None
        if confidences is not None:
            conf = check_shape(as_float_array(confidences, "confidences"), (id_arr.shape[0],), "confidences")
        _set_fields(self, id_arr, pos, check_stamp(stamp), str(frame_id), conf, int(skeleton_id), system, None)

    def __setattr__(self, name: str, value: Any) -> None:
        """Refuse: a skeleton is immutable."""
        raise AttributeError(f"Skeleton is immutable: cannot set {name!r} (build a new one, e.g. with transformed())")

    def index_of(self, joint_ids: Any) -> np.ndarray:
        """Row index of each requested id, -1 where the skeleton does not have it.

        Parameters
        ----------
        joint_ids : iterable of int
            The ids asked for.

        Returns
        -------
        ndarray of int, shape (K,)
            The row of each id, -1 where the skeleton lacks it.
        """
        index = self._index
        if index is None:
            index = {int(j): k for k, j in enumerate(self.ids.tolist())}
            object.__setattr__(self, "_index", index)
        get = index.get
        return np.array([get(int(j), -1) for j in joint_ids], dtype=np.int64)

    def position_of(self, joint_ids: Any) -> np.ndarray:
        """Positions ``(K, 3)`` of the requested ids, NaN rows for ids the skeleton lacks.

        Parameters
        ----------
        joint_ids : iterable of int
            The ids asked for.

        Returns
        -------
        ndarray, shape (K, 3)
            Their positions, NaN rows for ids the skeleton lacks.
        """
        idx = self.index_of(joint_ids)
        out = np.full((idx.size, 3), np.nan)
        ok = idx >= 0
        out[ok] = self.positions[idx[ok]]
        return out

    def transformed(self, transform: Any, frame_id: str | None = None) -> Skeleton:
        """Return a copy with positions mapped by ``transform`` (``p' = R p + t``) into ``frame_id``.

        Parameters
        ----------
        transform : Transform
            Any object whose ``apply`` maps ``(N, 3)`` points.
        frame_id : str, optional
            The new frame (default: this skeleton's).

        Returns
        -------
        Skeleton
            The same ids, stamp, confidences and system, the mapped positions.
        """
        pos = transform.apply(self.positions)
        if not isinstance(pos, np.ndarray) or pos.shape != self.positions.shape:
            raise InputError(f"Expected `transform.apply` to return {self.positions.shape} points.")
        # ids, confidences and stamp are this skeleton's, already checked: no second validation
        frame = self.frame_id if frame_id is None else str(frame_id)
        out = object.__new__(Skeleton)
        fields = (self.ids, pos, self.stamp, frame, self.confidences, self.skeleton_id, self.system)
        _set_fields(out, *fields, self._index)
        return out

    def __reduce__(self) -> tuple[Any, tuple]:
        """Pickle as the fields (a skeleton is immutable, so not through ``__setstate__``)."""
        fields = (self.ids, self.positions, self.stamp, self.frame_id, self.confidences, self.skeleton_id)
        return _unpickle, (*fields, self.system)

    def __len__(self) -> int:
        """Return the number of joints."""
        return int(self.ids.shape[0])

    def __repr__(self) -> str:
        """Show the stamp, frame, system and joint counts."""
        known = int(np.isfinite(self.positions).all(axis=1).sum())
        system = "" if self.system is None else f", system={self.system!r}"
        return (
            f"Skeleton(stamp={self.stamp:.6f}, frame_id={self.frame_id!r}{system}, joints={len(self)}, known={known})"
        )


_SET = object.__setattr__


def _unpickle(
    ids: np.ndarray,
    positions: np.ndarray,
    stamp: float,
    frame_id: str,
    confidences: np.ndarray | None,
    skeleton_id: int,
    system: str | None,
) -> Skeleton:
    """Rebuild a pickled skeleton (its fields were checked when it was made)."""
    out = object.__new__(Skeleton)
    _set_fields(out, ids, positions, stamp, frame_id, confidences, skeleton_id, system, None)
    return out


def _set_fields(
    obj: Skeleton,
    ids: np.ndarray,
    positions: np.ndarray,
    stamp: float,
    frame_id: str,
    confidences: np.ndarray | None,
    skeleton_id: int,
    system: str | None,
    index: dict[int, int] | None,
) -> None:
    """Set every field as given, with no check (the constructor and transformed() check first)."""
    _SET(obj, "ids", ids)
    _SET(obj, "positions", positions)
    _SET(obj, "stamp", stamp)
    _SET(obj, "frame_id", frame_id)
    _SET(obj, "confidences", confidences)
    _SET(obj, "skeleton_id", skeleton_id)
    _SET(obj, "system", system)
    _SET(obj, "_index", index)


def skeleton_stream(frames: Any, name: str) -> list[Skeleton]:
    """Return the skeletons of a stream, its None entries dropped; an InputError for anything else.

    Parameters
    ----------
    frames : iterable of Skeleton or None
        A skeleton stream.
    name : str
        The argument's name, for the error.

    Returns
    -------
    list of Skeleton
        The stream's skeletons, in order.
    """
    if isinstance(frames, (str, bytes)) or not hasattr(frames, "__iter__"):
        raise InputError(f"Expected `{name}` as a sequence of hdtfusion.Skeleton, got {type(frames).__name__}.")
    skels = [s for s in frames if s is not None]
    for s in skels:
        if not isinstance(s, Skeleton):
            raise InputError(f"Expected `{name}` to hold hdtfusion.Skeleton, got {type(s).__name__}.")
    return skels
