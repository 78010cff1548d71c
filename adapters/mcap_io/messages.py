"""Message definitions hdtfusion writes, and fast codecs for the skeleton message.

The definitions are the ROS 2 ones (Hi-ROS ``hiros_skeleton_msgs``, ``tf2_msgs``,
``visualization_msgs`` as of Humble), written with fully qualified field types so that Foxglove
resolves them; hdtfusion's own diagnostics and signal types are in ``hdtfusion_msgs``.
"""

from __future__ import annotations

import math
import struct
from functools import lru_cache
from typing import Any

import numpy as np

from hdtfusion.errors import InputError, ProtocolError

from .ros2msg import schema_text

# hiros_skeleton_msgs/Skeleton is StampedSkeleton without its header.
_SKELETON_FIELDS = """int32 id
builtin_interfaces/Time src_time
string src_frame
uint32 max_markers
uint32 max_links
float64 confidence
hiros_skeleton_msgs/Box bounding_box
hiros_skeleton_msgs/Marker[] markers
hiros_skeleton_msgs/Link[] links
"""

DEFINITIONS = {
    "hiros_skeleton_msgs/StampedSkeleton": "std_msgs/Header header\n" + _SKELETON_FIELDS,
    "hiros_skeleton_msgs/Skeleton": _SKELETON_FIELDS,
    "hiros_skeleton_msgs/SkeletonGroup": "std_msgs/Header header\nhiros_skeleton_msgs/Skeleton[] skeletons\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
    "hiros_skeleton_msgs/Box": "hiros_skeleton_msgs/KinematicState center\nfloat64 height\nfloat64 length\n"
    "float64 width\n",
    "hiros_skeleton_msgs/KinematicState": "geometry_msgs/Pose pose\ngeometry_msgs/Twist velocity\n"
    "geometry_msgs/Accel acceleration\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/Accel": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "hiros_skeleton_msgs/Marker": "int32 id\nstring name\nfloat64 confidence\n"
    "hiros_skeleton_msgs/KinematicState center\n",
    "hiros_skeleton_msgs/Link": "int32 id\nstring name\nint32 parent_marker\nint32 child_marker\nfloat64 confidence\n"
    "hiros_skeleton_msgs/KinematicState center\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/Transform transform\n",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n",
    "visualization_msgs/UVCoordinate": "float32 u\nfloat32 v\n",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data\n",
    "visualization_msgs/Marker": """int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
visualization_msgs/UVCoordinate[] uv_coordinates
string text
string mesh_resource
visualization_msgs/MeshFile mesh_file
bool mesh_use_embedded_materials
""",
    "visualization_msgs/MarkerArray": "visualization_msgs/Marker[] markers\n",
    "diagnostic_msgs/KeyValue": "string key\nstring value\n",
    "diagnostic_msgs/DiagnosticStatus": """byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3
byte level
string name
string message
string hardware_id
diagnostic_msgs/KeyValue[] values
""",
    "diagnostic_msgs/DiagnosticArray": "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n",
    "hdtfusion_msgs/AlignmentStep": """# One step of the hdtfusion skeleton aligner.
# header.stamp: the reference skeleton's stamp.
std_msgs/Header header
bool aligned
string skipped
float64 rms
int32 n_rotation_pairs
int32 n_clusters
bool flipped
float64 skew
geometry_msgs/Transform frame_transform
geometry_msgs/Transform transform
""",
    "hdtfusion_msgs/SignalChunk": """# Samples of one sensor stream (header.stamp: host time of the first sample).
std_msgs/Header header
string sensor
string unit
float64 sample_rate
uint32 channels
float64[] stamps
float64[] values
int64[] sensor_stamps_ns
uint32 gaps
""",
    "hdtfusion_msgs/Indicators": """# Named indicator values at one instant (header.stamp): angles, RULA/REBA scores.
std_msgs/Header header
string source
string[] names
float64[] values
""",
}

ROS_NAMES = {
    "StampedSkeleton": "hiros_skeleton_msgs/msg/StampedSkeleton",
    "SkeletonGroup": "hiros_skeleton_msgs/msg/SkeletonGroup",
    "TFMessage": "tf2_msgs/msg/TFMessage",
    "MarkerArray": "visualization_msgs/msg/MarkerArray",
    "AlignmentStep": "hdtfusion_msgs/msg/AlignmentStep",
    "SignalChunk": "hdtfusion_msgs/msg/SignalChunk",
    "Indicators": "hdtfusion_msgs/msg/Indicators",
    "DiagnosticArray": "diagnostic_msgs/msg/DiagnosticArray",
}


def schema_for(ros_name: str) -> bytes:
    """Return the ``ros2msg`` schema text of one of the types above (``pkg/msg/Type``)."""
    if not isinstance(ros_name, str):
        raise InputError(f"Expected a ROS 2 type name (pkg/msg/Type), got {ros_name!r}.")
    pkg, _, t = ros_name.partition("/msg/")
    if f"{pkg}/{t}" not in DEFINITIONS:
        raise InputError(f"{ros_name!r} is not one of hdtfusion's message types ({sorted(ROS_NAMES.values())}).")
    return schema_text(f"{pkg}/{t}", DEFINITIONS)


#: The MCAP channel metadata key that names a skeleton topic's joint system (``kinect``, ``xsens``, ...):
#: written by :class:`~hdtfusion.adapters.mcap_io.Recorder`, read by the skeleton readers.
SYSTEM_KEY = "joint_system"


#: The stamps a ROS time holds: ``int32`` seconds (1901-12-13 to 2038-01-19 as Unix time).
ROS_SECONDS = (-(2**31), 2**31)


def stamp_to_ros(stamp: float) -> tuple[int, int]:
    """Float seconds -> (sec, nanosec) with 0 <= nanosec < 1e9; an InputError for what is not such a time."""
    try:
        ns = round(float(stamp) * 1e9)
    except (TypeError, ValueError, OverflowError):  # not a number, NaN, an infinity
        raise InputError(f"Expected a stamp in seconds, got {stamp!r}.") from None
    sec = ns // 1_000_000_000
    if not ROS_SECONDS[0] <= sec < ROS_SECONDS[1]:
        raise InputError(f"The stamp {stamp!r} s does not fit a ROS time (int32 seconds).")
    return sec, ns % 1_000_000_000


def stamp_from_ros(sec: int, nanosec: int) -> float:
    """Return a ROS time (seconds, nanoseconds) as float seconds."""
    return sec + nanosec * 1e-9


# --- fast StampedSkeleton codec -----------------------------------------------------------------------
_NAN22 = struct.pack("<22d", *([math.nan] * 22))
_MARKER_TAIL_DOUBLES = 19  # KinematicState: pose 7 + twist 6 + accel 6


def _a(o: int, n: int) -> int:
    return (o + n - 1) & ~(n - 1)


def _put_string(out: bytearray, s: bytes) -> None:
    out.extend(b"\0" * ((-(len(out) - 4)) % 4))
    out.extend(struct.pack("<I", len(s) + 1))
    out.extend(s)
    out.extend(b"\0")


_ARANGE = np.arange(4096, dtype=np.int64)
_LAYOUTS: dict = {}  # (first marker offset, markers, name length) -> index arrays of the fast decoder
_MAX_CACHED_MARKERS = 256  # layouts of more markers are computed each time, never kept
_ONE_TWO_THREE = np.arange(1, 4)
_LATER_MARKER = np.dtype(
    {
        "names": ["id", "len", "conf", "tail"],
        "formats": ["<i4", "<u4", "<f8", ("<f8", _MARKER_TAIL_DOUBLES)],
        "offsets": [0, 4, 16, 24],
        "itemsize": 24 + 8 * _MARKER_TAIL_DOUBLES,
    }
)  # a marker starting at a multiple of 8 with an empty name: id, name length 1, NUL, padding, doubles


def encode_stamped_skeleton(
    stamp: float,
    frame_id: str,
    ids: np.ndarray,
    positions: np.ndarray,
    confidences: np.ndarray | None,
    skeleton_id: int = 0,
) -> bytes:
    """CDR bytes of a ``hiros_skeleton_msgs/StampedSkeleton`` with one marker per known joint.

    Joints with NaN positions are left out; unknown values (orientations, velocities, the box)
    are NaN as the message model prescribes; marker names are empty.
    """
    sec, nsec = stamp_to_ros(stamp)
    fid = frame_id.encode()
    out = bytearray(b"\x00\x01\x00\x00")
    out.extend(struct.pack("<iI", sec, nsec))
    _put_string(out, fid)
    out.extend(b"\0" * ((-(len(out) - 4)) % 4))
    known = np.isfinite(positions).all(axis=1)
    n = int(known.sum())
    out.extend(struct.pack("<iiI", skeleton_id, sec, nsec))
    _put_string(out, fid)
    out.extend(b"\0" * ((-(len(out) - 4)) % 4))
    out.extend(struct.pack("<II", n, 0))
    out.extend(b"\0" * ((-(len(out) - 4)) % 8))
    out.extend(struct.pack("<d", math.nan))
    out.extend(_NAN22)
    out.extend(struct.pack("<I", n))
    if n:
        tail = np.full((n, _MARKER_TAIL_DOUBLES), math.nan)
        tail[:, :3] = positions[known]
        conf = confidences[known] if confidences is not None else np.full(n, math.nan)
        kid = ids[known]
        # The first marker starts where the count ends (a multiple of 4, maybe not of 8).
        o0 = len(out) - 4
        pad = _a(o0 + 9, 8) - (o0 + 9)
        out.extend(
            struct.pack(f"<iIB{pad}x{1 + _MARKER_TAIL_DOUBLES}d", int(kid[0]), 1, 0, float(conf[0]), *tail[0].tolist())
        )
        if n > 1:
            rest = np.zeros(n - 1, dtype=_LATER_MARKER)
            rest["id"] = kid[1:]
            rest["len"] = 1
            rest["conf"] = conf[1:]
            rest["tail"] = tail[1:]
            out.extend(rest.tobytes())
    out.extend(b"\0" * ((-(len(out) - 4)) % 4))
    out.extend(struct.pack("<I", 0))  # links
    return bytes(out)


def decode_stamped_skeleton_fast(data: bytes | memoryview, grouped: bool = False):
    """Decode the hdtfusion-relevant fields of a skeleton message; see :func:`_decode_fast`.

    Raises :class:`~hdtfusion.ProtocolError` (with the bytes in hex) when the bytes are too short
    for what they announce.
    """
    try:
        return _decode_fast(data, grouped)
    except (struct.error, IndexError, ValueError) as exc:
        if isinstance(exc, ProtocolError):
            raise
        raise ProtocolError(f"skeleton message does not match its schema ({exc})", bytes(data[:64])) from exc


def _decode_fast(data: bytes | memoryview, grouped: bool = False):
    """Decode the fields hdtfusion needs from a ``StampedSkeleton`` without the generic decoder.

    Decode the fields hdtfusion needs from a little-endian ``StampedSkeleton`` (or each skeleton of
    a ``SkeletonGroup``) without a generic decoder. Returns a list of ``(stamp, frame_id,
    skeleton_id, ids, positions (n, 3), confidences, src_stamp, ...)`` and the layout's indices, or
    None when the message does not have the standard layout (the caller then uses the generic one).
    """
    buf = memoryview(data)
    if len(buf) < 8 or buf[0] != 0 or buf[1] != 1:
        return None
    body = buf[4:]
    L = len(body)
    u32 = struct.unpack_from

    def string(o):
        o = _a(o, 4)
        (n,) = u32("<I", body, o)
        end = o + 4 + n
        if end > L:
            raise ProtocolError("string runs past the end of the message", bytes(buf[:64]))
        return bytes(body[o + 4 : end - 1]).decode("utf-8", "replace") if n else "", end

    sec, nsec = u32("<iI", body, 0)
    frame, o = string(8)
    stamp = sec + nsec * 1e-9
    count = 1
    if grouped:
        o = _a(o, 4)
        (count,) = u32("<I", body, o)
        o += 4
        if count * 200 > L - o:  # a skeleton takes at least its header, box and two sequence lengths
            raise ProtocolError(f"{count:,} skeletons cannot fit in the {L - o:,} bytes left", bytes(buf[:64]))
    f64 = np.frombuffer(body, dtype="<f8", count=L // 8)
    i32 = np.frombuffer(body, dtype="<i4", count=L // 4)
    u32v = i32.view("<u4")
    out = []
    for _ in range(count):
        o = _a(o, 4)
        src_at = o + 4  # body offset of the skeleton's src_time (sec, nanosec)
        sid, ssec, snsec = u32("<iiI", body, o)
        src_frame, o = string(o + 12)
        o = _a(o, 4) + 8  # max_markers, max_links
        o = _a(o, 8) + 8 + 8 * 22  # confidence, bounding box
        (n,) = u32("<I", body, o)
        o += 4
        if n == 0:
            c = pos_idx = w = ids = np.empty(0, dtype=np.int64)
            pos, conf = np.empty((0, 3)), np.empty(0)
        else:
            (name_len,) = u32("<I", body, o + 4)
            # a marker takes at least its id, name and 20 doubles: refuse a count the bytes cannot hold
            # before anything of that size is made
            if n * (8 + name_len + 8 * (1 + _MARKER_TAIL_DOUBLES)) > L - o:
                raise ProtocolError(f"{n:,} markers cannot fit in the {L - o:,} bytes left", bytes(buf[:64]))
            w, c, pos_idx, o = _skeleton_marker_offsets(o, n, name_len)
            if o > L:
                raise ProtocolError(f"{n} markers run past the end of the message", bytes(buf[:64]))
            if (u32v[w + 1] != name_len).any():
                return None  # marker names of different lengths: not a fixed stride
            ids, conf, pos = i32[w].astype(np.int64), f64[c], f64[pos_idx]
        # links: skip them (hdtfusion does not use them) by walking their names
        o = _a(o, 4)
        (nl,) = u32("<I", body, o)
        o += 4
        for _ in range(nl):
            o = _a(string(o + 4)[1], 4) + 8
            o = _a(o, 8) + 8 + 8 * _MARKER_TAIL_DOUBLES
        src_stamp = stamp_from_ros(ssec, snsec)
        # then the indices of the confidences' and the positions' doubles (body offset / 8), of the ids'
        # words (body offset / 4; each name's length follows), and the src_time's offset
        frame_id = (src_frame or frame) if grouped else frame
        out.append((src_stamp if grouped else stamp, frame_id, sid, ids, pos, conf, src_stamp, c, pos_idx, w, src_at))
    return out


def _skeleton_marker_offsets(o: int, n: int, name_len: int) -> tuple:
    """Where ``n`` markers whose names all take ``name_len`` bytes lie, from body offset ``o``.

    Returns the words' indices of the ids (body offset / 4), the doubles' indices of the
    confidences and of the positions ``(n, 3)`` (body offset / 8), and the offset after the last
    marker. The first marker's confidence is aligned on its own; the later ones follow at a fixed
    stride. Small layouts are cached (a bounded number).
    """
    key = (o, n, name_len)
    hit = _LAYOUTS.get(key)
    if hit is not None:
        return hit
    conf0 = _a(o + 8 + name_len, 8)
    size0 = conf0 + 8 + 8 * _MARKER_TAIL_DOUBLES - o
    stride = _a(8 + name_len, 8) + 8 + 8 * _MARKER_TAIL_DOUBLES
    ar = _ARANGE[:n] if n <= _ARANGE.size else np.arange(n)
    offs = ar * stride + (o + size0 - stride)  # later markers: a fixed stride
    offs[0] = o
    end = int(offs[-1]) + (size0 if n == 1 else stride)
    c = (offs + _a(8 + name_len, 8)) >> 3
    c[0] = conf0 >> 3
    hit = (offs >> 2, c, c[:, None] + _ONE_TWO_THREE, end)
    if n <= _MAX_CACHED_MARKERS:  # the cache holds a bounded number of small layouts
        if len(_LAYOUTS) >= 256:
            _LAYOUTS.clear()
        _LAYOUTS[key] = hit
    return hit


class _Buf:
    """A little-endian CDR writer (offsets relative to the end of the encapsulation header)."""

    __slots__ = ("b",)

    def __init__(self) -> None:
        self.b = bytearray(b"\x00\x01\x00\x00")

    def align(self, n: int) -> None:
        k = (-(len(self.b) - 4)) % n
        if k:
            self.b.extend(b"\0" * k)

    def mark(self, align: int) -> int:
        """Return where the next field aligned to ``align`` bytes starts (its offset in the buffer)."""
        return len(self.b) + (-(len(self.b) - 4)) % align

    def pack(self, fmt: str, *values, align: int = 4) -> None:
        self.align(align)
        self.b.extend(struct.pack("<" + fmt, *values))

    def string(self, s: str) -> None:
        raw = s.encode()
        self.align(4)
        self.b.extend(struct.pack("<I", len(raw) + 1))
        self.b.extend(raw)
        self.b.extend(b"\0")


def encode_tf_message(stamp: float, transforms) -> bytes:
    """CDR of a ``tf2_msgs/TFMessage``.

    ``transforms`` is a list of ``(parent, child, (tx, ty, tz), (qx, qy, qz, qw))``; one message of
    :func:`encode_tf_messages`.
    """
    pairs = tuple((str(p), str(c)) for p, c, _, _ in transforms)
    values = np.array([[[*t, *q] for _, _, t, q in transforms]], dtype=float).reshape(1, len(pairs), 7)
    return encode_tf_messages(_one_stamp(stamp), pairs, values)[0]


def encode_tf_messages(stamps: np.ndarray, pairs: tuple[tuple[str, str], ...], values: np.ndarray) -> list[bytes]:
    """Encode ``tf2_msgs/TFMessage`` messages that share their frames, in columns.

    Parameters
    ----------
    stamps : ndarray, shape (S,)
        Each message's stamp (every transform of it), Unix seconds.
    pairs : tuple of (str, str)
        The ``(parent, child)`` of each transform, the same in every message.
    values : ndarray, shape (S, len(pairs), 7)
        Each transform's translation and quaternion ``(x, y, z, w)``.

    Returns
    -------
    list of bytes
        One CDR message per stamp.
    """
    template, dtype = _tf_layout(pairs)
    buf = bytearray(template * len(stamps))  # the fields are written into the messages' own bytes
    rows = np.frombuffer(buf, dtype=dtype)
    sec, nsec = _ros_times(stamps)
    for k in range(len(pairs)):
        rows[f"sec{k}"], rows[f"nsec{k}"], rows[f"tq{k}"] = sec, nsec, values[:, k]
    return _split(bytes(buf), len(template))


@lru_cache(maxsize=64)
def _tf_layout(pairs: tuple[tuple[str, str], ...]) -> tuple[bytes, np.dtype]:
    """Return the bytes of a TFMessage of these frames (zero stamps and values) and where its fields lie."""
    w = _Buf()
    fields: list[tuple[str, str, int]] = []
    w.pack("I", len(pairs))
    for k, (parent, child) in enumerate(pairs):
        fields += [(f"sec{k}", "<i4", w.mark(4)), (f"nsec{k}", "<u4", w.mark(4) + 4)]
        w.pack("iI", 0, 0)
        w.string(parent)
        w.string(child)
        fields.append((f"tq{k}", "(7,)<f8", w.mark(8)))
        w.pack("7d", *([0.0] * 7), align=8)
    return bytes(w.b), _layout_dtype(fields, len(w.b))


def tf_frames(data: bytes | memoryview) -> list[tuple[str, str]]:
    """Return the ``(parent, child)`` frame pairs of a little-endian CDR ``tf2_msgs/TFMessage``.

    Raises :class:`~hdtfusion.ProtocolError` (with the bytes) when the message is cut short.
    """
    b = bytes(data)
    out = []
    try:
        (n,) = struct.unpack_from("<I", b, 4)
        o = 4  # offsets count from the end of the encapsulation header
        if n > (len(b) - 8) // 64:  # a transform takes at least 64 bytes: refuse impossible counts
            raise ProtocolError(f"TFMessage announces {n} transforms in {len(b)} bytes", b)
        for _ in range(n):
            o = _a(o, 4) + 8  # stamp
            names = []
            for _ in range(2):
                o = _a(o, 4)
                (k,) = struct.unpack_from("<I", b, 4 + o)
                names.append(b[8 + o : 8 + o + max(k - 1, 0)].decode())
                o += 4 + k
            o = _a(o, 8) + 56
            if 4 + o > len(b):
                raise ProtocolError("TFMessage cut short", b)
            out.append((names[0], names[1]))
    except (struct.error, UnicodeDecodeError) as exc:
        raise ProtocolError(f"not a TFMessage ({exc})", b) from None
    return out


def encode_alignment_step(
    stamp: float,
    frame_id: str,
    skipped: str | None,
    rms: float,
    n_pairs: int,
    n_clusters: int,
    flipped: bool,
    skew: float,
    frame_tq,
    tq,
) -> bytes:
    """CDR of an ``hdtfusion_msgs/AlignmentStep``: one message of :func:`encode_alignment_steps`.

    ``frame_tq`` and ``tq`` are 7 floats (translation, quaternion xyzw), NaN when absent.
    """
    return encode_alignment_steps(
        _one_stamp(stamp),
        frame_id,
        [skipped],
        np.array([rms], dtype=float),
        np.array([n_pairs]),
        np.array([n_clusters]),
        np.array([flipped]),
        np.array([skew], dtype=float),
        np.array([frame_tq], dtype=float),
        np.array([tq], dtype=float),
    )[0]


def encode_alignment_steps(
    stamps: np.ndarray,
    frame_id: str,
    skipped: list[str | None],
    rms: np.ndarray,
    n_pairs: np.ndarray,
    n_clusters: np.ndarray,
    flipped: np.ndarray,
    skew: np.ndarray,
    frame_tq: np.ndarray,
    tq: np.ndarray,
) -> list[bytes]:
    """Encode ``hdtfusion_msgs/AlignmentStep`` messages in columns, those of one skip reason together.

    Parameters
    ----------
    stamps : ndarray, shape (S,)
        The steps' stamps, Unix seconds.
    frame_id : str
        The frame of every step.
    skipped : list of str or None
        Each step's skip reason, None for an aligned step.
    rms, skew : ndarray, shape (S,)
        The fits' residuals (m) and the pairing skews (s).
    n_pairs, n_clusters : ndarray of int, shape (S,)
        The rotation pairs used and the clusters in the buffer.
    flipped : ndarray of bool, shape (S,)
        Whether each reference skeleton was found mirrored.
    frame_tq, tq : ndarray, shape (S, 7)
        The frame's fit and the estimate (translation, quaternion xyzw), NaN when absent.

    Returns
    -------
    list of bytes
        One CDR message per step, in order.
    """
    out: list[bytes] = [b""] * len(stamps)
    sec, nsec = _ros_times(stamps)
    by_reason: dict[str | None, list[int]] = {}
    for i, reason in enumerate(skipped):
        by_reason.setdefault(reason, []).append(i)
    for reason, idx in by_reason.items():
        template, dtype = _alignment_step_layout(str(frame_id), reason)
        buf = bytearray(template * len(idx))  # the fields are written into the messages' own bytes
        rows = np.frombuffer(buf, dtype=dtype)
        for name, column in (
            ("sec", sec), ("nsec", nsec), ("rms", rms), ("n_pairs", n_pairs), ("n_clusters", n_clusters),
            ("flipped", flipped), ("skew", skew), ("frame_tq", frame_tq), ("tq", tq),
        ):  # fmt: skip
            rows[name] = np.asarray(column)[idx]
        for i, data in zip(idx, _split(bytes(buf), len(template))):
            out[i] = data
    return out


@lru_cache(maxsize=64)
def _alignment_step_layout(frame_id: str, skipped: str | None) -> tuple[bytes, np.dtype]:
    """Return the bytes of an AlignmentStep of this frame and skip reason, and where its fields lie.

    The values are zeros; the fields that vary between steps are named in the dtype.
    """
    w = _Buf()
    fields = [("sec", "<i4", w.mark(4)), ("nsec", "<u4", w.mark(4) + 4)]
    w.pack("iI", 0, 0)
    w.string(frame_id)
    w.pack("?", skipped is None, align=1)
    w.string(skipped or "")
    fields.append(("rms", "<f8", w.mark(8)))
    w.pack("d", 0.0, align=8)
    fields += [("n_pairs", "<i4", w.mark(4)), ("n_clusters", "<i4", w.mark(4) + 4)]
    w.pack("ii", 0, 0)
    fields.append(("flipped", "?", w.mark(1)))
    w.pack("?", False, align=1)
    fields.append(("skew", "<f8", w.mark(8)))
    w.pack("d", 0.0, align=8)
    fields.append(("frame_tq", "(7,)<f8", w.mark(8)))
    w.pack("7d", *([0.0] * 7), align=8)
    fields.append(("tq", "(7,)<f8", w.mark(8)))
    w.pack("7d", *([0.0] * 7), align=8)
    return bytes(w.b), _layout_dtype(fields, len(w.b))


def _layout_dtype(fields: list[tuple[str, str, int]], size: int) -> np.dtype:
    """Return a structured dtype of ``size`` bytes with each ``(name, format, offset)`` field."""
    if not fields:
        return np.dtype((np.void, size))
    names, formats, offsets = zip(*fields)
    return np.dtype({"names": list(names), "formats": list(formats), "offsets": list(offsets), "itemsize": size})


def _one_stamp(stamp: Any) -> np.ndarray:
    """Return a message's stamp as the column of one that the column encoders take (checked as a ROS time)."""
    stamp_to_ros(stamp)
    return np.array([float(stamp)])


def _ros_times(stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return :func:`stamp_to_ros` of every stamp: ``(sec, nanosec)`` arrays (its InputError too)."""
    try:
        st = np.asarray(stamps, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError("Expected stamps in seconds.") from None
    ns = np.round(st * 1e9)
    sec = np.floor_divide(ns, 1e9)
    fits = (sec >= ROS_SECONDS[0]) & (sec < ROS_SECONDS[1])  # False for NaN
    if not fits.all():
        stamp_to_ros(float(st[~fits].flat[0]))  # the first that does not: its error
    ns = ns.astype(np.int64)
    return ns // 1_000_000_000, ns % 1_000_000_000


def _split(raw: bytes, size: int) -> list[bytes]:
    """Return ``raw`` cut into consecutive messages of ``size`` bytes."""
    return [raw[k : k + size] for k in range(0, len(raw), size)]


def encode_marker_array(markers) -> bytes:
    """Encode a ``visualization_msgs/MarkerArray`` as CDR: one message of :func:`encode_marker_arrays`.

    CDR of a ``visualization_msgs/MarkerArray`` (Humble definition) for markers given as tuples
    ``(stamp, frame_id, ns, id, type, scale (3,), color (4,), lifetime_s, points (n, 3))``; the pose
    is the identity and every other field is empty.
    """
    spec = tuple(
        (str(frame_id), str(ns), int(mid), int(mtype), tuple(map(float, scale)), tuple(map(float, color)), float(life))
        for _, frame_id, ns, mid, mtype, scale, color, life, _ in markers
    )
    stamps = np.array([[m[0] for m in markers]], dtype=float).reshape(1, len(markers))
    points = [np.asarray(m[8], dtype=float).reshape(1, -1, 3) for m in markers]
    return encode_marker_arrays(stamps, spec, points)[0]


def encode_marker_arrays(stamps: np.ndarray, spec: tuple, points: list[np.ndarray]) -> list[bytes]:
    """Encode ``visualization_msgs/MarkerArray`` messages of one layout, in columns.

    Parameters
    ----------
    stamps : ndarray, shape (T, K)
        Each message's markers' stamps, Unix seconds (K markers per message).
    spec : tuple of K tuples
        Each marker's ``(frame_id, ns, id, type, scale (3,), color (4,), lifetime_s)``, the same in
        every message.
    points : list of K ndarrays, shape (T, n_k, 3)
        Each marker's points in every message.

    Returns
    -------
    list of bytes
        One CDR message per row. The bytes of the layout (everything but the stamps and the
        points' values) are made once and kept; each message is that template with its stamps
        and points written in.
    """
    template, dtype = _marker_layout(spec, tuple(p.shape[1] for p in points))
    T = stamps.shape[0]
    buf = bytearray(template * T)  # the fields are written into the messages' own bytes
    rows = np.frombuffer(buf, dtype=dtype)
    for k, p in enumerate(points):
        rows[f"sec{k}"], rows[f"nsec{k}"] = _ros_times(stamps[:, k])
        if p.shape[1]:
            rows[f"points{k}"] = p
    return _split(bytes(buf), len(template))


@lru_cache(maxsize=64)
def _marker_layout(spec: tuple, counts: tuple[int, ...]) -> tuple[bytes, np.dtype]:
    """Return a layout's bytes (stamps 0, points 0) and where each marker's stamp and points lie."""
    w = _Buf()
    w.pack("I", len(spec))
    fields: list[tuple[str, str, int]] = []
    for k, ((frame_id, ns, mid, mtype, scale, color, lifetime), n) in enumerate(zip(spec, counts)):
        fields += [(f"sec{k}", "<i4", w.mark(4)), (f"nsec{k}", "<u4", w.mark(4) + 4)]
        w.pack("iI", 0, 0)
        w.string(frame_id)
        w.string(ns)
        w.pack("iii", mid, mtype, 0)
        w.pack("7d", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, align=8)
        w.pack("3d", *scale, align=8)
        w.pack("4f", *color)
        ls = int(lifetime)
        w.pack("iI", ls, round((lifetime - ls) * 1e9))
        w.pack("?", False, align=1)
        w.pack("I", n)
        if n:
            fields.append((f"points{k}", f"({n},3)<f8", w.mark(8)))
            w.align(8)
            w.b.extend(bytes(24 * n))
        w.pack("I", 0)  # colors
        w.string("")  # texture_resource
        w.pack("iI", 0, 0)  # texture.header.stamp
        w.string("")  # texture.header.frame_id
        w.string("")  # texture.format
        w.pack("I", 0)  # texture.data
        w.pack("I", 0)  # uv_coordinates
        w.string("")  # text
        w.string("")  # mesh_resource
        w.string("")  # mesh_file.filename
        w.pack("I", 0)  # mesh_file.data
        w.pack("?", False, align=1)  # mesh_use_embedded_materials
    return bytes(w.b), _layout_dtype(fields, len(w.b))


class SkeletonEncoder:
    """:func:`encode_stamped_skeleton` with the layout cached per (frame, ids, known joints, skeleton id).

    A message then costs two stamp writes and one scatter of the doubles into a copy of the template.
    The bytes are identical to :func:`encode_stamped_skeleton`'s.
    """

    #: Frames written together at most by :meth:`encode_many` (bounds its memory to a block).
    BLOCK = 4096

    def __init__(self, max_layouts: int = 64) -> None:
        self._cache: dict = {}
        self._max = max_layouts

    def encode(
        self,
        stamp: float,
        frame_id: str,
        ids: np.ndarray,
        positions: np.ndarray,
        confidences: np.ndarray | None,
        skeleton_id: int = 0,
    ) -> bytes:
        """Encode one skeleton as a ``StampedSkeleton`` (one marker per known joint)."""
        known = np.isfinite(positions).all(axis=1)
        hit = self._template(frame_id, ids, known, confidences is None, skeleton_id)
        if hit is None:  # pragma: no cover - our own layout always decodes
            return encode_stamped_skeleton(stamp, frame_id, ids, positions, confidences, skeleton_id)
        template, src, conf_idx, pos_idx = hit
        sec, nsec = stamp_to_ros(stamp)
        out = bytearray(template)
        struct.pack_into("<iI", out, 4, sec, nsec)
        struct.pack_into("<iI", out, 4 + src, sec, nsec)
        f64 = np.frombuffer(out, dtype="<f8", count=(len(out) - 4) // 8, offset=4)
        if pos_idx.size:
            f64[pos_idx] = positions[known]
            if confidences is not None:
                f64[conf_idx] = confidences[known]
        return bytes(out)

    def _template(self, frame_id: str, ids: np.ndarray, known: np.ndarray, no_conf: bool, skeleton_id: int):
        """Return the template of one layout and where its varying fields go.

        ``(template, source-time offset, confidence and position indexes)`` of one layout, made
        once (None if the fast decoder cannot find the fields of the template).
        """
        key = (frame_id, ids.tobytes(), known.tobytes(), skeleton_id, no_conf)
        hit = self._cache.get(key)
        if hit is None:
            if len(self._cache) >= self._max:
                self._cache.clear()
            template = bytearray(
                encode_stamped_skeleton(
                    0.0, frame_id, ids, np.where(known[:, None], 0.0, np.nan), None if no_conf else np.zeros(len(ids)),
                    skeleton_id,
                )
            )  # fmt: skip
            layout = _decode_fast(bytes(template))
            if layout is None or len(layout) != 1:  # pragma: no cover - our own layout always decodes
                return None
            # offsets of the stamp fields and of each marker's doubles (body offsets / 8)
            src = 8 + ((4 + len(frame_id.encode()) + 1 + 3) & ~3) + 4  # header stamp, frame id, then id
            hit = self._cache[key] = (template, src, layout[0][7], layout[0][8])
        return hit

    def encode_many(
        self,
        stamps: np.ndarray,
        frame_id: str,
        ids: np.ndarray,
        positions: np.ndarray,
        confidences: np.ndarray | None,
        skeleton_id: int = 0,
    ) -> list[bytes]:
        """Encode every row of a skeleton series, the rows of one layout together.

        :meth:`encode` of every row of ``positions (T, J, 3)`` (``confidences (T, J)``) at
        ``stamps (T,)``, the rows of one layout (the same known joints) written together into copies
        of its template with numpy; the bytes are :meth:`encode`'s, row for row.
        """
        T = len(stamps)
        out: list[bytes] = []
        known = np.isfinite(positions).all(axis=2)
        sec, nsec = (a.astype(np.int32).view(np.uint32) for a in _ros_times(stamps))
        # runs of frames with the same known joints (one layout), in blocks of at most BLOCK rows
        starts = np.flatnonzero(np.r_[True, (known[1:] != known[:-1]).any(axis=1)]) if T else np.zeros(0, int)
        bounds = [(int(a), int(b)) for a, b in zip(starts, np.r_[starts[1:], T])]
        for a, b in bounds:
            mask = known[a]
            hit = self._template(frame_id, ids, mask, confidences is None, skeleton_id)
            if hit is None:  # pragma: no cover - a layout encode() could not cache: one by one
                for r in range(a, b):
                    c = None if confidences is None else confidences[r]
                    out.append(self.encode(float(stamps[r]), frame_id, ids, positions[r], c, skeleton_id))
                continue
            template, src, conf_idx, pos_idx = hit
            L = len(template)
            base = np.frombuffer(bytes(template), dtype=np.uint8)
            for i in range(a, b, self.BLOCK):
                rows = slice(i, min(i + self.BLOCK, b))
                n = rows.stop - rows.start
                buf = np.tile(base, (n, 1))
                words = buf[:, 4 : 4 + (L - 4) // 4 * 4].view("<u4")
                for at in (0, src // 4):  # the header's stamp, then the skeleton's source time
                    words[:, at], words[:, at + 1] = sec[rows], nsec[rows]
                if pos_idx.size:
                    f64 = buf[:, 4 : 4 + (L - 4) // 8 * 8].view("<f8")
                    f64[:, pos_idx] = positions[rows][:, mask]
                    if confidences is not None:
                        f64[:, conf_idx] = confidences[rows][:, mask]
                out.extend(row.tobytes() for row in buf)
        return out
