"""Azure Kinect body-tracking exports.

CSV with one column triple per joint, and the JSON of the Azure Kinect body-tracking offline
processor.

Positions are in the depth camera frame (x right, y down, z forward); the CSV is in metres, the
JSON in millimetres (converted). Rows or frames without a body become ``None`` (a skipped frame),
never zero positions.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

import hdtfusion as hf
from hdtfusion.errors import InputError, ProtocolError
from hdtfusion.joints import joint_id

from ._files import read_text, refuse_foreign

__all__ = ["read_csv", "read_json", "read_json_bodies"]


@refuse_foreign("Azure Kinect CSV")
def read_csv(path, *, time_unit: float = 1e-3, frame_id: str = "depth_camera_link") -> list[hf.Skeleton | None]:
    """Skeletons of a body-tracking CSV.

    A ``time`` column (ms since the Unix epoch by default) and ``<Joint>PosX/Y/Z`` per joint (K4ABT
    names: ``Pelvis``, ``SpineNaval``, ``ShoulderRight``...), optionally
    ``<Joint>Conf``/``<Joint>Confidence``. Returns one entry per row, None for a row without a body (all
    positions zero). Stamps in Unix seconds.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    time_unit : float
        Seconds per unit of the ``time`` column.
    frame_id : str
        The skeletons' frame.

    Returns
    -------
    list of Skeleton or None
        One entry per row.
    """
    p = Path(path)
    with io.StringIO(read_text(p, "Azure Kinect CSV"), newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise ProtocolError(f"{p}: empty file") from None
        rows = [r for r in reader if r]
    cols = {name.strip(): k for k, name in enumerate(header)}
    if "time" not in cols:
        raise ProtocolError(f"{p}: no 'time' column (columns: {header[:6]}...)")
    joints, conf_cols = _joint_columns(p, cols)
    if not joints:
        raise ProtocolError(f"{p}: no <Joint>PosX/Y/Z columns")
    ids = np.array(sorted(joints), dtype=np.int64)
    idx = np.array([joints[j] for j in ids])
    try:
        data = np.array(rows, dtype=float)
    except ValueError as exc:
        raise ProtocolError(f"{p}: a row is not numeric ({exc})") from exc
    if data.ndim != 2 or data.shape[1] != len(header):
        raise ProtocolError(f"{p}: rows do not all have {len(header)} columns")
    out: list[hf.Skeleton | None] = []
    for row in data:
        pos = row[idx]
        if not np.any(pos):
            out.append(None)
            continue
        conf = np.array([row[conf_cols[j]] for j in ids]) if conf_cols else None
        out.append(hf.Skeleton(ids, pos, row[cols["time"]] * time_unit, frame_id, conf, system="kinect"))
    return out


def _joint_columns(p: Path, cols: dict[str, int]) -> tuple[dict[int, tuple[int, int, int]], dict[int, int]]:
    """Each joint's position columns (x, y, z) and confidence column, by joint id."""
    joints: dict[int, tuple[int, int, int]] = {}
    conf_cols: dict[int, int] = {}
    for name in cols:
        if not name.endswith("PosX"):
            continue
        base = name[:-4]
        try:
            j = joint_id("kinect", base)
        except InputError as exc:
            raise ProtocolError(f"{p}: column {name!r}: {exc}") from exc
        try:
            joints[j] = (cols[base + "PosX"], cols[base + "PosY"], cols[base + "PosZ"])
        except KeyError as exc:
            raise ProtocolError(f"{p}: joint {base!r} lacks column {exc.args[0]!r}") from exc
        for suffix in ("Conf", "Confidence"):
            if base + suffix in cols:
                conf_cols[j] = cols[base + suffix]
    return joints, conf_cols


@refuse_foreign("Azure Kinect JSON")
def read_json(
    path, *, body_id: int | None = None, start_time: float = 0.0, frame_id: str = "depth_camera_link"
) -> list[hf.Skeleton | None]:
    """Read the skeletons of an Azure Kinect offline processor's JSON.

    Skeletons of the Azure Kinect offline processor's JSON (``frames[].bodies[].joint_positions``
    in mm, ``timestamp_usec``). One entry per frame: the given ``body_id`` (default: the first body
    of the frame), or None when the frame has no such body. Stamps: ``start_time`` +
    ``timestamp_usec`` / 1e6. :func:`read_json_bodies` gives every body of each frame (the body ids
    are per track, so the first body is not always the operator: the aligner can tell).

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file.
    body_id : int, optional
        The body to keep.
    start_time : float
        Added to every stamp, seconds.
    frame_id : str
        The skeletons' frame.

    Returns
    -------
    list of Skeleton or None
        One entry per frame.
    """
    out: list[hf.Skeleton | None] = []
    for bodies in read_json_bodies(path, start_time=start_time, frame_id=frame_id):
        out.append(next((b for b in bodies if body_id is None or b.skeleton_id == body_id), None))
    return out


@refuse_foreign("Azure Kinect JSON")
def read_json_bodies(path, *, start_time: float = 0.0, frame_id: str = "depth_camera_link") -> list[list[hf.Skeleton]]:
    """Read every body of every frame of an Azure Kinect offline processor's JSON.

    One list per frame (empty when the frame has no body), the bodies in the file's order, each
    with its ``body_id`` as :attr:`~hdtfusion.Skeleton.skeleton_id`. Flattened, it is the
    reference stream :func:`hdtfusion.align_sequence` takes (the bodies of one stamp together); a
    frame's list is what :meth:`hdtfusion.SkeletonAligner.push_reference` takes.

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file.
    start_time : float
        Added to every stamp, seconds.
    frame_id : str
        The skeletons' frame.

    Returns
    -------
    list of list of Skeleton
        One list per frame.
    """
    p = Path(path)
    try:
        doc = json.loads(read_text(p, "Azure Kinect JSON"))
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"{p}: not valid JSON ({exc})") from exc
    if not isinstance(doc, dict) or "frames" not in doc:
        raise ProtocolError(f"{p}: expected an object with a 'frames' list")
    names = doc.get("joint_names")
    ids = np.array([joint_id("kinect", n) for n in names], dtype=np.int64) if names else None
    out: list[list[hf.Skeleton]] = []
    for k, fr in enumerate(doc["frames"]):
        stamp = start_time + float(fr.get("timestamp_usec", 0)) / 1e6
        out.append([_body(p, k, body, ids, stamp, frame_id) for body in fr.get("bodies") or []])
    return out


def _body(p: Path, k: int, body: dict, ids: np.ndarray | None, stamp: float, frame_id: str) -> hf.Skeleton:
    """One body of frame ``k`` as a skeleton (positions from mm)."""
    pos = np.asarray(body.get("joint_positions", []), dtype=float) / 1000.0
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ProtocolError(f"{p}: frame {k}: joint_positions must be a list of [x, y, z]")
    jids = ids if ids is not None and ids.size == pos.shape[0] else np.arange(pos.shape[0])
    conf = body.get("confidence_level")
    return hf.Skeleton(
        jids,
        pos,
        stamp,
        frame_id,
        None if conf is None else np.asarray(conf, dtype=float),
        skeleton_id=int(body.get("body_id", 0)),
        system="kinect",
    )
