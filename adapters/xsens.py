"""Xsens MVN exports: BVH (forward kinematics from the HIERARCHY) and MVNX (segment positions).

Frames and units
----------------
An MVN BVH export is Y-up, in metres, with rotations in degrees applied in the channel order the
HIERARCHY declares (``Yrotation Xrotation Zrotation`` means ``R = R_y R_x R_z``, each about the
axis of the joint's frame as it is after the previous ones). By default positions are converted to
a Z-up right-handed frame, ``(x, y, z)_zup = (x, -z, y)_bvh`` (a +90° turn about x), and the
skeletons' ``frame_id`` says which: ``"xsens_bvh_zup"`` or ``"xsens_bvh"``. Frame 0 of an MVN BVH is
the reference (T/N) pose and is skipped unless asked for.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import hdtfusion as hf
from hdtfusion.errors import ProtocolError
from hdtfusion.joints import BVH_JOINTS, XSENS_SEGMENTS

from ._files import read_text, refuse_foreign

__all__ = ["BvhJoint", "parse_bvh", "read_bvh", "read_mvnx"]

_BVH_IDS = {name: i for i, name in BVH_JOINTS.items()}
_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass
class BvhJoint:
    """A BVH joint: its name, parent, offset and channels."""

    name: str
    parent: int  # index into the joint list, -1 for the root
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    first_channel: int = 0


@refuse_foreign("BVH")
def parse_bvh(text: str, source: str = "<bvh>") -> tuple[list[BvhJoint], float, np.ndarray]:
    """Parse a BVH file: ``(joints without End Sites, frame time in s, motion (frames, channels))``.

    Parameters
    ----------
    text : str
        The file's text.
    source : str
        Its name, for errors.

    Returns
    -------
    joints : list of BvhJoint
        The joints, End Sites left out.
    frame_time : float
        Seconds per frame.
    motion : ndarray, shape (frames, channels)
        The channels' values.

    Raises
    ------
    ProtocolError
        For a malformed hierarchy or a motion section that does not match it.
    """
    tokens = text.split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise ProtocolError(f"{source}: does not start with HIERARCHY")
    hierarchy = _BvhHierarchy(tokens, source)
    i = hierarchy.parse()
    n_channels = hierarchy.n_channels
    if i >= len(tokens):
        raise ProtocolError(f"{source}: no MOTION section")
    try:
        n_frames = int(tokens[i + 2])
        frame_time = float(tokens[i + 5])
    except (IndexError, ValueError) as exc:
        raise ProtocolError(f"{source}: MOTION header must be 'Frames: N' and 'Frame Time: dt'") from exc
    values = tokens[i + 6 :]
    if n_channels <= 0 or n_frames < 0:
        raise ProtocolError(
            f"{source}: MOTION needs channels and a frame count >= 0 (channels {n_channels}, frames {n_frames})"
        )
    if len(values) != n_frames * n_channels:
        raise ProtocolError(
            f"{source}: MOTION holds {len(values)} values, expected {n_frames} frames x {n_channels} channels"
        )
    motion = np.array(values, dtype=float).reshape(n_frames, n_channels)
    return hierarchy.joints, frame_time, motion


class _BvhHierarchy:
    """The HIERARCHY section, token by token: the joints, their offsets and channels (End Sites skipped)."""

    _END_SITE = -2  # the stack's mark of an End Site's braces

    def __init__(self, tokens: list[str], source: str) -> None:
        self.tokens = tokens
        self.source = source
        self.joints: list[BvhJoint] = []
        self.stack: list[int] = []  # the open braces: a joint's index, or _END_SITE
        self.n_channels = 0
        self.in_end = 0
        self.pending_end = False

    def parse(self) -> int:
        """Read up to MOTION; returns its token's index (the end of the tokens when there is none)."""
        i = 1
        while i < len(self.tokens) and self.tokens[i] != "MOTION":
            i = self._token(i)
        return i

    def _token(self, i: int) -> int:
        tok, tokens = self.tokens[i], self.tokens
        if tok in ("ROOT", "JOINT"):
            self.joints.append(BvhJoint(tokens[i + 1], self.stack[-1] if self.stack else -1, np.zeros(3)))
            return i + 2
        if tok == "End":
            self.pending_end = True
            return i + 2
        if tok in ("{", "}"):
            self._brace(tok)
            return i + 1
        if tok == "OFFSET":
            vals = np.array([float(v) for v in tokens[i + 1 : i + 4]])
            if not self.in_end:
                self.joints[-1].offset = vals
            return i + 4
        if tok == "CHANNELS":
            k = int(tokens[i + 1])
            self.joints[-1].channels = tokens[i + 2 : i + 2 + k]
            self.joints[-1].first_channel = self.n_channels
            self.n_channels += k
            return i + 2 + k
        raise ProtocolError(f"{self.source}: unexpected token {tok!r} in HIERARCHY")

    def _brace(self, tok: str) -> None:
        if tok == "{":
            self.in_end += self.pending_end
            self.stack.append(self._END_SITE if self.pending_end else len(self.joints) - 1)
            self.pending_end = False
        elif not self.stack:
            raise ProtocolError(f"{self.source}: unbalanced braces in HIERARCHY")
        elif self.stack.pop() == self._END_SITE:
            self.in_end -= 1


def _forward_kinematics(joints: list[BvhJoint], motion: np.ndarray) -> np.ndarray:
    """Global joint positions (frames, joints, 3) in the BVH frame."""
    F = motion.shape[0]
    Rg = np.empty((len(joints), F, 3, 3))
    pg = np.empty((len(joints), F, 3))
    for j, jt in enumerate(joints):
        ch = jt.channels
        local_t = np.broadcast_to(jt.offset, (F, 3)).copy()
        rot_axes, rot_cols = "", []
        for k, c in enumerate(ch):
            col = motion[:, jt.first_channel + k]
            if c.endswith("position"):
                local_t[:, "XYZ".index(c[0])] += col
            elif c.endswith("rotation"):
                rot_axes += c[0]
                rot_cols.append(col)
        if rot_axes:
            R = Rotation.from_euler(rot_axes.upper(), np.stack(rot_cols, axis=1), degrees=True).as_matrix()
        else:
            R = np.broadcast_to(np.eye(3), (F, 3, 3))
        if jt.parent < 0:
            Rg[j], pg[j] = R, local_t
        else:
            P = jt.parent
            pg[j] = np.einsum("fij,fj->fi", Rg[P], local_t) + pg[P]
            Rg[j] = Rg[P] @ R
    return pg.transpose(1, 0, 2)


@refuse_foreign("BVH")
def read_bvh(
    path,
    start_time: float = 0.0,
    include_reference_pose: bool = False,
    *,
    z_up: bool = True,
    frame_id: str | None = None,
) -> list[hf.Skeleton]:
    """Skeletons of an Xsens MVN BVH export, one per motion frame.

    Parameters
    ----------
    path : str or os.PathLike
        The BVH file.
    start_time : float
        Stamp (seconds) of the first returned frame; the others follow at the file's frame time.
    include_reference_pose : bool
        Also return frame 0, MVN's reference pose (it then gets ``start_time``).
    z_up : bool
        Convert the Y-up BVH positions to Z-up (see the module docstring).
    frame_id : str, optional
        The skeletons' frame (``xsens_bvh_zup`` or ``xsens_bvh`` by default).

    Returns
    -------
    list of Skeleton
        ids = MVN segment ids 1-23 (the BVH joints in file order), positions = segment origins in
        metres.

    Examples
    --------
    >>> from hdtfusion.adapters import xsens
    >>> frames = xsens.read_bvh("sbj01_bend1.bvh")                      # doctest: +SKIP
    >>> frames[0].ids.tolist() == list(range(1, 24))                   # doctest: +SKIP
    True
    """
    p = Path(path)
    joints, dt, motion = parse_bvh(read_text(p, "BVH"), str(p))
    pos = _forward_kinematics(joints, motion)
    if z_up:
        pos = pos @ _ZUP.T
    ids = np.array([_BVH_IDS.get(j.name, k + 1) for k, j in enumerate(joints)], dtype=np.int64)
    if len(set(ids.tolist())) != ids.size:
        ids = np.arange(1, len(joints) + 1)
    first = 0 if include_reference_pose else 1
    fid = frame_id or ("xsens_bvh_zup" if z_up else "xsens_bvh")
    return [
        hf.Skeleton(ids, pos[k], start_time + (k - first) * dt, fid, system="xsens") for k in range(first, pos.shape[0])
    ]


@refuse_foreign("MVNX")
def read_mvnx(path, start_time: float | None = None) -> list[hf.Skeleton]:
    """Skeletons of an MVNX (MVN's XML export).

    The ``position`` of each ``normal`` frame (calibration frames are skipped), ids from the ``segment``
    list.

    Stamps: the frame's ``ms`` attribute (Unix milliseconds) when present and ``start_time`` is not
    given; otherwise ``start_time`` (default 0) + the frame's ``time`` (ms since the recording start).

    Parameters
    ----------
    path : str or os.PathLike
        The MVNX file.
    start_time : float, optional
        Added to every frame's time (the file's own ``ms`` stamps by default).

    Returns
    -------
    list of Skeleton
        One per frame.
    """
    p = Path(path)
    try:
        root = ET.fromstring(read_text(p, "MVNX"))
    except ET.ParseError as exc:
        raise ProtocolError(f"{p}: not valid XML ({exc})") from exc

    def strip(tag):
        return re.sub(r"^\{.*\}", "", tag)

    seg_ids: list[int] = []
    frames: list = []
    for el in root.iter():
        tag = strip(el.tag)
        if tag == "segment" and el.get("label"):
            label = el.get("label", "")
            sid = el.get("id")
            known = {n: i for i, n in XSENS_SEGMENTS.items()}
            seg_ids.append(int(sid) if sid and sid.isdigit() else known.get(label, len(seg_ids) + 1))
        elif tag == "frame" and el.get("type", "normal") == "normal":
            frames.append(el)
    if not seg_ids:
        raise ProtocolError(f"{p}: no <segment> definitions")
    ids = np.array(seg_ids, dtype=np.int64)
    out = []
    for fr in frames:
        pos_el = next((c for c in fr if strip(c.tag) == "position"), None)
        if pos_el is None or not (pos_el.text or "").strip():
            continue
        vals = np.array(pos_el.text.split(), dtype=float)
        if vals.size != 3 * ids.size:
            raise ProtocolError(f"{p}: frame {fr.get('index')} has {vals.size} position values for {ids.size} segments")
        if start_time is None and fr.get("ms"):
            stamp = float(fr.get("ms")) / 1000.0
        else:
            stamp = (start_time or 0.0) + float(fr.get("time", "0")) / 1000.0
        out.append(hf.Skeleton(ids, vals.reshape(-1, 3), stamp, "xsens", system="xsens"))
    return out
