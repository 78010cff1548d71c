"""A skeleton stream as arrays: :class:`SkeletonSeries`, one row per frame.

The readers build it without a Python object per frame (``hdtfusion.adapters.mcap_io``'s
``read_skeleton_series``), and :func:`hdtfusion.align_sequence` takes it as it is. Rows with the
same stamp, in a row, are the bodies a tracker saw at that stamp (docs/operators.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .skeleton import Skeleton

__all__ = ["SkeletonSeries", "series_arrays"]


def series_arrays(data: Any, system: str | None, ids: Any) -> tuple[Any, Any, Any, Any]:
    """Return ``(positions, system, ids, stamps)`` of a :class:`SkeletonSeries`, or of loose arrays.

    A series brings its own positions, joint ids, system and stamps; a ``system`` given with it
    must be the series' (``ids`` cannot be). Loose arrays pass through, with no stamps.

    Parameters
    ----------
    data : SkeletonSeries or array_like
        The skeletons.
    system : str or None
        The joint system asked for.
    ids : array_like or None
        The columns' joint ids asked for.

    Returns
    -------
    tuple
        As above (``stamps`` None for arrays).
    """
    from .errors import InputError

    if not isinstance(data, SkeletonSeries):
        return data, system, ids, None
    if ids is not None:
        raise InputError("A SkeletonSeries brings its own joint ids: pass `ids` only with arrays.")
    if system is not None and data.system is not None and system != data.system:
        raise InputError(f"The series is of system {data.system!r}, not {system!r}.")
    return data.positions, system or data.system, data.ids, data.stamps


@dataclass
class SkeletonSeries:
    """A skeleton topic as arrays, one row per message (in file order, then sorted by stamp).

    Attributes
    ----------
    stamps : (T,) seconds
    ids : (J,) int, the joint ids seen anywhere in the topic, increasing
    positions : (T, J, 3) metres, NaN where a frame lacks the joint
    confidence : (T, J), NaN where a frame lacks the joint or gives none
    frame_id : str, the frame of the first message
    system : str or None, the joint system the channel names, else guessed from the ids
    """

    stamps: np.ndarray
    ids: np.ndarray
    positions: np.ndarray
    confidence: np.ndarray
    frame_id: str
    system: str | None

    def __post_init__(self) -> None:
        """Check that the arrays agree in shape (one row per frame, one column per joint id)."""
        from .errors import InputError

        try:
            T, J = np.shape(self.stamps)[0], np.shape(self.ids)[0]
            shapes = (np.shape(self.stamps), np.shape(self.ids), np.shape(self.positions), np.shape(self.confidence))
        except (IndexError, TypeError, ValueError):
            raise InputError(
                "Expected array fields: stamps (T,), ids (J,), positions (T, J, 3), confidence (T, J)."
            ) from None
        if shapes != ((T,), (J,), (T, J, 3), (T, J)):
            raise InputError(
                f"Expected stamps (T,), ids (J,), positions (T, J, 3), confidence (T, J); got shapes {shapes}."
            )

    def __len__(self) -> int:
        """Return the number of rows (messages)."""
        return int(self.stamps.size)

    def position_of(self, ids: Any) -> np.ndarray:
        """Return the positions of some joints, in the order asked, NaN where the topic lacks one.

        Positions ``(T, len(ids), 3)`` of the joints ``ids`` in that order (NaN for a joint the topic
        never has), as :meth:`hdtfusion.Skeleton.position_of` gives them for one frame.

        Parameters
        ----------
        ids : array_like of int
            The joints asked for.

        Returns
        -------
        ndarray, shape (T, len(ids), 3)
            As above.
        """
        want = np.asarray(ids)
        out = np.full((len(self), want.size, 3), np.nan)
        col = np.searchsorted(self.ids, want)
        have = (col < self.ids.size) & (self.ids[np.minimum(col, self.ids.size - 1)] == want)
        out[:, have] = self.positions[:, col[have]]
        return out

    def rows(self, start: int, stop: int | None = None) -> SkeletonSeries:
        """Return the frames ``start:stop`` (views of this series' arrays).

        Parameters
        ----------
        start, stop : int
            As a slice.

        Returns
        -------
        SkeletonSeries
            As above.
        """
        k = slice(start, stop)
        return SkeletonSeries(
            self.stamps[k], self.ids, self.positions[k], self.confidence[k], self.frame_id, self.system
        )

    def skeleton(self, k: int) -> Skeleton:
        """Row ``k`` as a :class:`~hdtfusion.Skeleton` (the joints it holds).

        Parameters
        ----------
        k : int
            The row.

        Returns
        -------
        Skeleton
            As above.
        """
        known = np.isfinite(self.positions[k]).all(axis=1)
        return Skeleton(
            self.ids[known],
            self.positions[k][known],
            float(self.stamps[k]),
            self.frame_id,
            self.confidence[k][known],
            system=self.system,
        )
