"""The floor-plan figure of a workcell.

Its zones, the camera, and the body's track on the floor coloured by RULA action level (``hdtfusion
demo`` and ``hdtfusion wellbeing --workcell``).

matplotlib comes from the ``plots`` extra and is imported when the figure is drawn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import require
from ..workcell import Occupancy, Workcell

__all__ = ["ZONE_COLOURS", "figure_floor_plan", "zone_lines"]

#: Fill colour of each kind of zone.
ZONE_COLOURS = {"station": "#c8e6c9", "robot": "#ffcdd2", "restricted": "#ffe0b2", "walkway": "#eeeeee"}
#: Track colour of each RULA action level (0: not scored).
_LEVEL_COLOURS = {0: "#9e9e9e", 1: "#2e7d32", 2: "#f9a825", 3: "#ef6c00", 4: "#c62828"}


def figure_floor_plan(
    workcell: Workcell,
    track: Occupancy,
    out: Path,
    *,
    levels: np.ndarray | None = None,
    drifting: Occupancy | None = None,
    camera_xy: tuple[float, float] | None = None,
    title: str = "Floor plan",
    name: str = "floor_plan.png",
) -> Path:
    """Draw the workcell's floor plan with the fused track.

    Draw the zones, the camera (when ``camera_xy``), the fused track ``track`` (coloured by the
    RULA action level per frame, ``levels``) and, thin and grey, a ``drifting`` track (the suit
    registered once) into ``out/name``.

    Parameters
    ----------
    workcell : Workcell
        The zones.
    track : Occupancy
        The fused track.
    out : Path
        The folder.
    levels : ndarray, optional
        The RULA action level per frame, to colour the track.
    drifting : Occupancy, optional
        The suit registered once, drawn in grey.
    camera_xy : (float, float), optional
        Where the camera stands.
    title : str
        The figure's title.
    name : str
        The file's name.

    Returns
    -------
    Path
        The figure.
    """
    mpl = require("matplotlib", "plots", "the floor-plan figure")
    mpl.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Polygon

    fig, ax = plt.subplots(figsize=(8, 6.5))
    for z in reversed(workcell.zones):  # the first listed wins where zones overlap: drawn on top
        ax.add_patch(Polygon(z.polygon, closed=True, fc=ZONE_COLOURS[z.kind], ec="#616161", lw=0.8, alpha=0.8))
        cx, cy = z.polygon.mean(axis=0)
        ax.annotate(z.name, (cx, cy), ha="center", va="center", fontsize=8, color="#424242")
    k = max(1, len(track) // 6000)
    handles: list = []
    if drifting is not None:
        xy = drifting.floor_xy[::k]
        ax.plot(xy[:, 0], xy[:, 1], color="#757575", lw=0.5, alpha=0.7)
        handles.append(Line2D([], [], color="#757575", lw=1, label="inertial only (registered once)"))
    xy = track.floor_xy[::k]
    lv = np.zeros(len(xy), dtype=int) if levels is None else np.asarray(levels)[::k]
    ax.scatter(xy[:, 0], xy[:, 1], s=3, c=[_LEVEL_COLOURS.get(int(v), "#9e9e9e") for v in lv], linewidths=0)
    labels = {1: "RULA 1", 2: "RULA 2", 3: "RULA 3", 4: "RULA 4"} if levels is not None else {0: "fused pelvis"}
    handles += [Line2D([], [], ls="", marker="o", color=_LEVEL_COLOURS[v], label=t) for v, t in labels.items()]
    if camera_xy is not None:
        ax.plot(*camera_xy, "^", color="tab:purple", ms=10)
        handles.append(Line2D([], [], ls="", marker="^", color="tab:purple", label="camera"))
    kinds = {z.kind for z in workcell.zones}
    handles += [Patch(fc=c, ec="#616161", label=kind) for kind, c in ZONE_COLOURS.items() if kind in kinds]
    ax.legend(handles=handles, fontsize=7, loc="best")
    ax.set_aspect("equal", adjustable="box")
    shown = [track.floor_xy, *(z.polygon for z in workcell.zones)]
    if drifting is not None:
        shown.append(drifting.floor_xy)
    if camera_xy is not None:
        shown.append(np.array([camera_xy], dtype=float))
    pts = np.vstack(shown)
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("floor a (m)")
    ax.set_ylabel("floor b (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(out) / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def zone_lines(table: dict[str, np.ndarray]) -> list[str]:
    """Return a Markdown table of :func:`hdtfusion.workcell.per_zone`'s result.

    Parameters
    ----------
    table : dict
        :func:`hdtfusion.workcell.per_zone`'s result.

    Returns
    -------
    list of str
        The Markdown lines.
    """

    def pct(x: float) -> str:
        return "" if not np.isfinite(x) else f"{100 * x:.1f} %"

    def num(x: float, fmt: str = ".1f") -> str:
        return "" if not np.isfinite(x) else format(x, fmt)

    lines = [
        "| zone | kind | time (min) | visits | intrusions | RULA 3-4 | REBA ≥ 3 | trunk flexion (°) | "
        "upper-arm elevation (°) | HR (bpm) | RMSSD (ms) | SCR/min |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i in range(len(table["zone"])):
        if table["time_s"][i] <= 0 and table["zone"][i] == "outside":
            continue
        lines.append(
            f"| {table['zone'][i]} | {table['kind'][i]} | {table['time_s'][i] / 60:.1f} | {table['visits'][i]} | "
            f"{table['intrusions'][i]} | {pct(table['rula_high_share'][i])} | {pct(table['reba_high_share'][i])} | "
            f"{num(table['trunk_flexion_median_deg'][i])} | {num(table['upper_arm_elevation_median_deg'][i])} | "
            f"{num(table['heart_rate_bpm'][i])} | {num(table['rmssd_ms'][i])} | "
            f"{num(table['scr_rate_per_min'][i], '.2f')} |"
        )
    return lines
