"""The indicator tables the live session, the reports and the batch summary share.

Their column names, the per-step table of the ergonomics and the CSV writer.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .. import ergonomics as E

__all__ = ["ANGLES", "EDA_NAMES", "HRV_NAMES", "step_table", "write_table"]

#: Angles written per step (their medians over the step).
ANGLES = (
    "trunk_flexion",
    "trunk_lateral_bend",
    "trunk_twist",
    "neck_flexion",
    "upper_arm_flexion_left",
    "upper_arm_flexion_right",
    "upper_arm_abduction_left",
    "upper_arm_abduction_right",
    "elbow_flexion_left",
    "elbow_flexion_right",
    "knee_flexion_left",
    "knee_flexion_right",
)


#: The columns of the live HRV and EDA indicators (``/hdtfusion/hrv``, ``/hdtfusion/eda``).
HRV_NAMES = (
    "heart_rate_bpm",
    "rmssd_ms",
    "sdnn_ms",
    "pnn50",
    "mean_nn_ms",
    "lf_ms2",
    "hf_ms2",
    "lf_hf",
    "n_beats",
    "n_artefacts",
    "quality",
)
EDA_NAMES = ("tonic_uS", "scr_rate_per_min", "scr_count", "scr_amplitude_uS", "n_samples")


def step_table(
    stamps: np.ndarray, angles: E.JointAngles, rula: E.RulaScores, reba: E.RebaScores, starts: np.ndarray
) -> dict[str, np.ndarray]:
    """One row per step, the steps beginning at the frame indices ``starts``.

    Its first stamp, the worst RULA grand score and action level, the worst REBA final score and risk
    level, and the median of each of :data:`ANGLES` (NaN where the step has no finite value).

    Parameters
    ----------
    stamps : ndarray, shape (T,)
        The frames' stamps.
    angles : JointAngles
        Their angles.
    rula : RulaScores
        Their RULA scores.
    reba : RebaScores
        Their REBA scores.
    starts : ndarray of int
        The first frame of each step.

    Returns
    -------
    dict of str to ndarray
        The table's columns.
    """
    table: dict[str, np.ndarray] = {"stamp": stamps[starts]}
    table["rula_grand"] = np.maximum.reduceat(rula.grand, starts)
    table["rula_action_level"] = np.maximum.reduceat(rula.action_level, starts)
    table["reba_final"] = np.maximum.reduceat(reba.final, starts)
    table["reba_risk_level"] = np.maximum.reduceat(reba.risk_level, starts)
    # every step's frames as a row, padded with NaN: one median over the rows, not one per step
    bounds = np.r_[starts, stamps.size]
    lengths = np.diff(bounds)
    cols = np.arange(int(lengths.max(initial=0)))
    index = starts[:, None] + cols[None, :]
    pad = cols[None, :] >= lengths[:, None]
    index[pad] = 0
    for name in ANGLES:
        rows = getattr(angles, name)[index]
        rows[pad] = np.nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a step with no finite value: NaN, as wanted
            table[name] = np.nanmedian(rows, axis=1) if rows.size else np.full(len(starts), np.nan)
    return table


def write_table(table: dict[str, np.ndarray], path: Path) -> Path:
    """Return a table of equal-length columns as CSV.

    A header of the names, floats with 6 decimals, text as it is (quoted when it holds a comma).

    Parameters
    ----------
    table : dict of str to ndarray
        The columns.
    path : Path
        The CSV file.

    Returns
    -------
    Path
        The file.
    """
    names = list(table)
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in zip(*(table[n] for n in names)):
            f.write(",".join(f"{v:.6f}" if isinstance(v, float) else str(v) for v in map(_plain, row)) + "\n")
    return path


def _plain(v: Any) -> Any:
    if isinstance(v, str):
        return f'"{v}"' if ("," in v or '"' in v) else v
    return float(v) if isinstance(v, (float, np.floating)) else int(v)
