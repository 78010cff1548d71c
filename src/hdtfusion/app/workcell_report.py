"""``hdtfusion wellbeing --workcell``: where the operator was in a recording, and the indicators per zone.

The zones need the fused skeleton: the recording's ``/hdtfusion/aligned_skeleton`` (written by
``hdtfusion align``). A recording without one is aligned first, into ``DIR/aligned.mcap``, and the
command says so. The posture scores are those of the inertial stream (the alignment does not change
them); each frame's zone is that of the aligned skeleton at the same stamp.
"""

from __future__ import annotations

import os
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError, HdtfusionError, InputError
from ..joints import joint_ids
from ..progress import stage
from ..workcell import Occupancy, Workcell, occupancy, per_zone
from ..workcell.occupancy import nearest
from .tables import write_table

if TYPE_CHECKING:
    from .physiology_report import PhysiologyResult

__all__ = ["ALIGNED_TOPIC", "WorkcellResult", "workcell_of_recording", "write_workcell"]

#: Where ``hdtfusion align`` writes the fused skeleton.
ALIGNED_TOPIC = "/hdtfusion/aligned_skeleton"


@dataclass
class WorkcellResult:
    """The occupancy of a recording and its per-zone table."""

    workcell: Workcell
    occupancy: Occupancy
    table: dict[str, np.ndarray]
    source: str  # the recording the aligned skeleton came from
    frame: str  # the aligned skeleton's frame
    levels: np.ndarray | None  # RULA action level per occupancy frame (for the figure)

    @property
    def extent(self) -> str:
        """The floor extent of the pelvis track, in the workcell's floor coordinates."""
        xy = self.occupancy.floor_xy[np.isfinite(self.occupancy.floor_xy).all(axis=1)]
        if not len(xy):
            return "no frame with a pelvis"
        return f"a {xy[:, 0].min():.2f} to {xy[:, 0].max():.2f} m, b {xy[:, 1].min():.2f} to {xy[:, 1].max():.2f} m"


def workcell_of_recording(
    path: Any,
    workcell: Workcell,
    *,
    work_dir: Path,
    ergonomics: Any = None,
    physiology: PhysiologyResult | None = None,
    progress: bool = True,
    operator: Any = None,
    operators: tuple = (),
) -> WorkcellResult:
    """Return the occupancy and per-zone indicators of a recording.

    Occupancy and per-zone indicators of a recording (aligning it into ``work_dir`` first when
    it holds no aligned skeleton). ``ergonomics`` holds per-frame scores with ``stamps``, ``angles``,
    ``rula``, ``reba`` (a :class:`~hdtfusion.app.wellbeing.WellbeingResult` or a
    :class:`~hdtfusion.workcell.PostureSeries`).

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    workcell : Workcell
        The zones.
    work_dir : Path
        Where an aligned copy is written when needed.
    ergonomics : WellbeingResult, optional
        The recording's ergonomics.
    physiology : PhysiologyResult, optional
        Its physiology.
    progress : bool
        Show progress lines.
    operator : Operator, optional
        One operator of a cell: their aligned skeleton (under their name, ``align`` of a cell)
        is the one placed in the zones.
    operators : tuple of Operator
        The cell's operators, for the alignment made here when the recording has none (made once
        into ``work_dir``, for every operator).

    Returns
    -------
    WorkcellResult
        As above.
    """
    from hdtfusion.adapters import mcap_io

    from .align_job import suit_topics

    topic = ALIGNED_TOPIC if operator is None else suit_topics(operator.inertial, operator.name)[1]

    if not isinstance(workcell, Workcell):
        raise InputError(f"Expected a Workcell, got {type(workcell).__name__}.")
    if not isinstance(path, (str, os.PathLike)) or not isinstance(work_dir, (str, os.PathLike)):
        raise InputError(f"Expected the recording and the working folder as paths, got {path!r} and {work_dir!r}.")
    source = Path(path)
    shown = str(source)
    if topic not in {t.topic for t in mcap_io.topics(source, time_ranges=False)}:
        from .align_job import align_recording

        aligned = Path(work_dir) / "aligned.mcap"
        if not aligned.exists():  # (a cell's: made for its first operator, read for the others)
            print(
                f"{source} holds no {topic}: aligning it first into {aligned.name} in the output folder",
                file=sys.stderr,
            )
            align_recording(source, aligned, progress=progress, operators=operators or None)
        source, shown = aligned, f"{aligned.name} (aligned here from {path})"
    with stage(f"reading {topic}", enabled=progress):
        series = mcap_io.read_skeleton_series(source, topic)
    frame, stamps = series.frame_id, series.stamps
    P = series.position_of(joint_ids("xsens"))
    T_cell = _to_workcell_frame(frame, workcell, source)  # None: the skeleton's own frame
    if T_cell is not None:
        P = T_cell.apply(P.reshape(-1, 3)).reshape(P.shape)
    up = workcell.up
    if up is None:
        suit = None
        if operator is not None:  # the suit's own transform among the cell's
            first = mcap_io.first_skeletons(source, [operator.inertial])
            suit = first[operator.inertial].frame_id if operator.inertial in first else None
        up = _estimated_up(source, frame, suit)
        up = up if T_cell is None else T_cell.rotation @ up
    occ = occupancy(P, stamps, workcell, system="xsens", up=up)
    table = per_zone(
        occ,
        ergonomics=ergonomics,
        hrv=physiology.hrv if physiology else None,
        eda=physiology.eda if physiology else None,
        window_s=physiology.window_s if physiology else 60.0,
    )
    levels = None
    if ergonomics is not None:  # each frame's RULA level: that of the nearest scored frame
        levels = np.asarray(ergonomics.rula.action_level)[nearest(np.asarray(ergonomics.stamps), stamps)]
    return WorkcellResult(workcell, occ, table, shown, frame, levels)


def _to_workcell_frame(frame: str, workcell: Workcell, source: Path) -> Any:
    """Return ``T_workcell_skeleton`` from the recording's ``/tf_static``, or None.

    ``T_workcell_skeleton`` from the recording's ``/tf_static``, or None when the workcell is in
    the skeleton's own frame.
    """
    if workcell.frame in ("camera", frame):
        return None
    from hdtfusion.adapters import mcap_io

    try:
        return mcap_io.read_frame_tree(source).lookup(workcell.frame, frame)
    except HdtfusionError as exc:
        raise ConfigError(
            f"the frame {workcell.frame!r} is not joined to the aligned skeleton's frame {frame!r} by /tf_static "
            f"({exc}); use 'camera' for the skeleton's own frame",
            key="workcell.frame",
        ) from None


def _estimated_up(source: Path, frame: str, suit: str | None = None) -> np.ndarray:
    """Return the inertial suit's z axis (gravity-aligned) in the aligned skeleton's frame.

    The normalised median of the third column of the ``/tf`` rotations from that frame to the suit's
    root.
    """
    from hdtfusion.adapters import mcap_io

    by_child: dict[str, list[np.ndarray]] = {}
    for _, parent, child, T, _topic in mcap_io.iter_transforms(source, ("/tf",)):
        if parent == frame:
            by_child.setdefault(child, []).append(T.rotation[:, 2])
    if not by_child:
        raise ConfigError(
            f"the vertical is not known: {source} has no /tf from {frame!r} (the alignment's); set workcell.up",
            key="workcell.up",
        )
    child = suit if suit in by_child else Counter({c: len(v) for c, v in by_child.items()}).most_common(1)[0][0]
    z = np.median(np.stack(by_child[child]), axis=0)
    return z / np.linalg.norm(z)


def _events(events: list, fields: tuple[str, ...], names: list[str], path: Path) -> Path:
    """Visits or intrusions as a CSV table: the zone's name, then ``fields`` of each."""
    table = {"zone": np.array([names[e.zone] for e in events], dtype=object)}
    table |= {f: np.array([getattr(e, f) for e in events], dtype=float) for f in fields}
    return write_table(table, path)


def write_workcell(result: WorkcellResult, out: Path, *, plots: bool = True) -> tuple[list[str], list[Path]]:
    """``zones.csv``, ``visits.csv``, ``intrusions.csv`` and ``floor_plan.png`` into ``out``.

    Returns the report's lines and the files.

    Parameters
    ----------
    result : WorkcellResult
        The zones' indicators.
    out : Path
        The folder.
    plots : bool
        Draw the floor plan.

    Returns
    -------
    lines : list of str
        The report's lines.
    files : list of Path
        The files.
    """
    from .floorplan import zone_lines

    occ, cell = result.occupancy, result.workcell
    files = [write_table(result.table, out / "zones.csv")]
    names = [z.name for z in cell.zones]
    files.append(_events(occ.visits, ("start_s", "end_s", "duration_s", "walked_m"), names, out / "visits.csv"))
    files.append(_events(occ.intrusions, ("start_s", "end_s", "min_distance_m"), names, out / "intrusions.csv"))
    extent = result.extent
    lines = [
        "",
        "## Workcell",
        "",
        f"Zones from the aligned skeleton of `{result.source}` (frame `{result.frame}`, workcell frame "
        f"`{cell.frame}`, vertical {np.round(occ.up, 3).tolist()}); the floor extent of the pelvis track is "
        f"{extent}. Posture scores come from the inertial suit and do not depend on the alignment; the zones do.",
        "",
        *zone_lines(result.table),
        "",
        f"{len(occ.visits)} visits (`visits.csv`), {len(occ.intrusions)} intrusions of a hand or the head into "
        "robot or restricted zones (`intrusions.csv`).",
    ]
    if plots:
        from .floorplan import figure_floor_plan

        fig = figure_floor_plan(
            cell, occ, out, levels=result.levels, title="Where the operator was (pelvis by RULA action level)"
        )
        files.append(fig)
        lines += ["", f"![{fig.stem}]({fig.name})"]
    return lines, files
