"""``hdtfusion wellbeing``: the well-being indicators of a whole recording, as tables and a report.

The ergonomics are here; the heart-rate variability and electrodermal activity of the
recording's physiological streams are in :mod:`hdtfusion.app.physiology_report`.

The indicators come from the recording's inertial (Xsens MVN) skeleton stream. Its frame is
gravity-aligned (z up) even while it drifts, and the joint angles do not depend on where the
person stands or faces, so the alignment (which moves and turns the skeleton, but does not tilt
it) changes none of them: the inertial stream is read as it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import ergonomics as E
from ..errors import HdtfusionError
from ..joints import joint_ids
from ..progress import stage
from .tables import ANGLES, step_table, write_table

if TYPE_CHECKING:
    from .physiology_report import PhysiologyResult
    from .workcell_report import WorkcellResult

__all__ = [
    "RULA_BANDS",
    "RULA_LEVELS",
    "WellbeingResult",
    "ergonomics_of_recording",
    "high_share",
    "score_recording",
    "write_wellbeing",
]


@dataclass
class WellbeingResult:
    """Per-frame scores and the per-step table of a recording."""

    topic: str
    stamps: np.ndarray  # (T,) host seconds of the frames
    angles: E.JointAngles
    rula: E.RulaScores
    reba: E.RebaScores
    zones: dict[str, np.ndarray]
    table: dict[str, np.ndarray]  # per step: stamp, rula_grand (max), reba_final (max), angle medians


def ergonomics_of_recording(
    path: Any, *, moving_topic: str | None = None, step_s: float = 1.0, progress: bool = True, series: Any = None
):
    """Score the ergonomics of every inertial skeleton of a recording.

    Joint angles, RULA, REBA and ISO zones of every inertial skeleton of a recording, and a table of
    one row per ``step_s`` seconds (the worst RULA and REBA scores and the median angles of the step).

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    moving_topic : str, optional
        The inertial skeleton topic (guessed when not given).
    step_s : float
        The table's step, seconds.
    progress : bool
        Show progress lines.
    series : SkeletonSeries, optional
        The topic's skeletons, already read (``mcap_io.read_streams``); read here when not given.

    Returns
    -------
    WellbeingResult
        As above.
    """
    from hdtfusion.adapters import mcap_io

    if not step_s > 0:
        raise HdtfusionError(f"expected a step > 0 seconds, got {step_s!r}")
    if moving_topic is None:
        _, moving_topic = mcap_io.guess_skeleton_topics(path)
    if series is None:
        with stage(f"reading {moving_topic}", enabled=progress):
            series = mcap_io.read_skeleton_series(path, moving_topic)  # arrays, no object per frame
    if series.system != "xsens":
        raise HdtfusionError(f"{moving_topic} is not an Xsens MVN skeleton stream (segment ids 1-23)")
    P, stamps = series.position_of(joint_ids("xsens")), series.stamps
    with stage("scoring", enabled=progress):
        angles = E.joint_angles(P, "xsens")
        rula = E.rula(angles, stamps=stamps)
        reba = E.reba(angles, stamps=stamps)
        zones = E.posture_zones(angles)
    step = np.floor((stamps - stamps[0]) / step_s).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, step[1:] != step[:-1]])
    table = step_table(stamps, angles, rula, reba, starts)
    return WellbeingResult(moving_topic, stamps, angles, rula, reba, zones, table)


def score_recording(
    path: Any,
    *,
    moving_topic: str | None = None,
    step_s: float = 1.0,
    progress: bool = True,
    heart: dict | None = None,
    kinds: dict[str, str] | None = None,
) -> tuple[WellbeingResult | None, PhysiologyResult, str]:
    """Return the ergonomics and the physiology of a recording: ``(ergonomics, physiology, why)``.

    The ergonomics are None, with ``why`` saying why, when the recording has physiological streams but
    no inertial skeleton; with neither, or when a ``moving_topic`` given cannot be scored, the
    ergonomics' error is raised.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    moving_topic : str, optional
        The inertial skeleton topic.
    step_s : float
        The table's step, seconds.
    progress : bool
        Show progress lines.
    heart : dict, optional
        ``hr_rest``, ``hr_max`` and ``age`` for the relative heart rate (see
        :func:`~hdtfusion.app.physiology_report.physiology_of_recording`).
    kinds : dict, optional
        The physiological topics to read by kind (``ecg``, ``rr``, ``eda``; one operator's of a
        cell); by default the recording's first of each kind.

    Returns
    -------
    ergonomics : WellbeingResult or None
        As above.
    physiology : PhysiologyResult
        As above.
    why : str
        As above.
    """
    from hdtfusion.adapters import mcap_io

    from .physiology_report import physiology_of_recording, signal_topics

    kinds = signal_topics(path) if kinds is None else kinds
    wanted = sorted(set(kinds.values()))
    try:  # the skeletons and the signals in one pass over the file
        topic = moving_topic or mcap_io.guess_skeleton_topics(path)[1]
        with stage(f"reading {topic} and {len(wanted)} signal topic(s)", enabled=progress):
            streams = mcap_io.read_streams(path, skeletons=[topic], signals=wanted)
    except HdtfusionError as exc:
        alone = physiology_of_recording(path, progress=progress, kinds=kinds, **(heart or {}))
        return _physiology_alone(alone, exc, moving_topic)
    # the ergonomics first, so that the skeletons' arrays are freed before the physiology's
    failed: HdtfusionError | None = None
    try:
        result = ergonomics_of_recording(
            path, moving_topic=topic, step_s=step_s, progress=progress, series=streams.skeletons.pop(topic)
        )
    except HdtfusionError as exc:
        result, failed = None, exc
    physiology = physiology_of_recording(path, progress=progress, signals=streams.signals, kinds=kinds, **(heart or {}))
    if failed is not None:
        return _physiology_alone(physiology, failed, moving_topic)
    return result, physiology, ""


def _physiology_alone(physiology: Any, exc: HdtfusionError, moving_topic: str | None) -> tuple[None, Any, str]:
    """Return the physiology with no ergonomics, and why.

    The ergonomics' error is raised when there is no physiology or the topic was asked for.
    """
    if not physiology or moving_topic is not None:
        raise exc
    return None, physiology, str(exc)


def high_share(levels: np.ndarray, stamps: np.ndarray, scored: np.ndarray | None = None) -> float:
    """Return the share of the scored time in levels 3 and 4.

    Share of the scored time in action or risk levels 3 and 4 (``scored`` as for
    :func:`hdtfusion.ergonomics.time_in_levels`: by default the frames whose level is not
    :data:`~hdtfusion.ergonomics.NOT_SCORED`).

    Parameters
    ----------
    levels : ndarray of int
        The levels per frame.
    stamps : ndarray
        Their stamps.
    scored : ndarray of bool, optional
        Which frames were scored.

    Returns
    -------
    float
        In [0, 1].
    """
    shares = E.time_in_levels(levels, stamps, scored=scored)
    return sum(shares.get(k, (0.0, 0.0))[1] for k in (3, 4))


RULA_LEVELS = {1: "1 acceptable", 2: "2 investigate", 3: "3 change soon", 4: "4 change now"}
#: Figure bands of the RULA grand score by action level: (low, high, colour).
RULA_BANDS = ((0.5, 2.5, "#c8e6c9"), (2.5, 4.5, "#fff9c4"), (4.5, 6.5, "#ffe0b2"), (6.5, 7.5, "#ffcdd2"))
_REBA_LEVELS = {0: "negligible", 1: "low", 2: "medium", 3: "high", 4: "very high"}


def write_wellbeing(
    result: WellbeingResult | None,
    out: Path,
    *,
    source: str = "",
    plots: bool = True,
    physiology: PhysiologyResult | None = None,
    workcell: WorkcellResult | None = None,
) -> list[Path]:
    """Write the well-being report of a recording into ``out``.

    Write ``report.md`` into ``out`` with the ergonomics of ``result`` (``indicators.csv``, the
    per-step table, and with matplotlib ``ergonomics_timeline.png`` and ``ergonomics_angles.png``)
    and the HRV and EDA of ``physiology`` (``hrv.csv``, ``eda.csv``, ``physiology.png``), each when
    given, and the zones of ``workcell`` (``zones.csv``, ``visits.csv``, ``intrusions.csv``,
    ``floor_plan.png``); returns the files.

    Parameters
    ----------
    result : WellbeingResult or None
        The ergonomics.
    out : Path
        The folder.
    source : str
        The recording's name, for the report.
    plots : bool
        Draw the figures.
    physiology : PhysiologyResult, optional
        The physiology.
    workcell : WorkcellResult, optional
        The zones.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    lines = ["# Well-being report", "", f"Recording: `{source}`."]
    if result is not None:
        lines += _ergonomics(result, out, plots, files)
    if physiology:
        from .physiology_report import physiology_lines, write_physiology

        written = write_physiology(physiology, out, plots=plots)
        files += written
        lines += physiology_lines(physiology)
        lines += ["", *[f"![{p.stem}]({p.name})" for p in written if p.suffix == ".png"]]
    if workcell is not None:
        from .workcell_report import write_workcell

        more, written = write_workcell(workcell, out, plots=plots)
        lines += more
        files += written
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    files.append(report)
    return files


def _ergonomics(result: WellbeingResult, out: Path, plots: bool, files: list[Path]) -> list[str]:
    csv = write_table(result.table, out / "indicators.csv")
    files.append(csv)
    figs = _figures(result, out) if plots else []
    files += figs
    t = result.stamps
    lines = [
        "",
        "## Ergonomics",
        "",
        f"Skeleton stream `{result.topic}` ({t.size:,} frames over {t[-1] - t[0]:.1f} s). "
        "RULA (McAtamney & Corlett 1993) and REBA (Hignett & McAtamney 2000) per frame, from the joint angles "
        "of the inertial skeleton; the parts positions cannot tell (load, coupling, arm support) at their "
        "defaults (docs/ergonomics.md).",
        "",
        "### Time in each RULA action level",
        "",
        _level_table(result.rula.action_level, t, RULA_LEVELS),
        "",
        "### Time in each REBA risk level",
        "",
        _level_table(result.reba.risk_level, t, _REBA_LEVELS),
        "",
        "### ISO 11226 posture zones (share of the time)",
        "",
        "| body part | acceptable | conditional | not recommended |",
        "|---|---|---|---|",
    ]
    for part, z in result.zones.items():
        shares = E.time_in_levels(z, t)
        cells = [f"{100 * shares.get(k, (0.0, 0.0))[1]:.1f} %" for k in (1, 2, 3)]
        lines.append(f"| {part.replace('_', ' ')} | " + " | ".join(cells) + " |")
    lines += ["", "### Angles (median, 95th percentile)", "", "| angle | median | p95 |", "|---|---|---|"]
    for name in ANGLES:
        v = getattr(result.angles, name)
        v = v[np.isfinite(v)]
        if v.size:
            lines.append(f"| {name.replace('_', ' ')} | {np.median(v):.1f}° | {np.percentile(v, 95):.1f}° |")
    if figs:
        lines += ["", *[f"![{p.stem}]({p.name})" for p in figs]]
    lines += ["", f"The per-step table is `{csv.name}` (worst scores and median angles per step)."]
    return lines


def _level_table(levels: np.ndarray, stamps: np.ndarray, labels: dict[int, str], scored=None) -> str:
    """Return the time in each level (shares of the scored time) and the time not scored.

    The seconds add up to the recording's duration (plus one frame).
    """
    shares = E.time_in_levels(levels, stamps, scored=scored)
    rows = ["| level | seconds | share of the scored time |", "|---|---|---|"]
    for k in sorted(labels):
        sec, share = shares.get(k, (0.0, 0.0))
        rows.append(f"| {labels[k]} | {sec:.1f} | {100 * share:.1f} % |")
    rows.append(f"| not scored (a joint missing) | {E.unscored_seconds(levels, stamps, scored=scored):.1f} | |")
    return "\n".join(rows)


def _figures(result: WellbeingResult, out: Path) -> list[Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    from matplotlib.patches import Patch

    t = (result.table["stamp"] - result.table["stamp"][0]) / 60.0
    fig, ax = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True)
    reba_bands = [(0, 1.5, "#c8e6c9"), (1.5, 3.5, "#f0f4c3"), (3.5, 7.5, "#fff9c4"), (7.5, 10.5, "#ffe0b2")]
    reba_bands.append((10.5, 15.5, "#ffcdd2"))
    panels = (
        (ax[0], "rula_grand", RULA_BANDS, 7.5, "RULA grand score", [RULA_LEVELS[k] for k in sorted(RULA_LEVELS)]),
        (ax[1], "reba_final", reba_bands, 15.5, "REBA final score", [_REBA_LEVELS[k] for k in sorted(_REBA_LEVELS)]),
    )
    for a, key, bands, top, label, names in panels:
        for lo, hi, color in bands:
            a.axhspan(lo, hi, color=color, zorder=0)
        a.step(t, result.table[key], where="post", color="k", lw=0.8)
        a.set_ylim(0.5, top)
        a.set_ylabel(label)
        kind = "action level" if key.startswith("rula") else "risk level"
        handles = [Patch(color=c, label=n) for (_, _, c), n in zip(bands, names)]
        a.legend(handles=handles, title=kind, fontsize=7, title_fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax[0].set_title(f"Worst score of each step of {result.table['stamp'][1] - result.table['stamp'][0]:.0f} s"
                    f" on {result.topic}" if len(t) > 1 else f"Scores on {result.topic}")  # fmt: skip
    ax[1].set_xlabel("minutes")
    fig.tight_layout()
    timeline = out / "ergonomics_timeline.png"
    fig.savefig(timeline, dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(10, 4))
    data = [getattr(result.angles, n)[np.isfinite(getattr(result.angles, n))] for n in ANGLES]
    ax.boxplot(data, whis=(5, 95), showfliers=False)
    ax.set_xticks(range(1, len(ANGLES) + 1), [n.replace("_", "\n") for n in ANGLES], fontsize=7)
    ax.set_ylabel("degrees (5-95 %)")
    ax.set_xlabel("joint angle")
    ax.set_title("Joint angles over the recording: median, quartiles, 5-95 % whiskers", fontsize=10)
    fig.tight_layout()
    dist = out / "ergonomics_angles.png"
    fig.savefig(dist, dpi=100)
    plt.close(fig)
    return [timeline, dist]
