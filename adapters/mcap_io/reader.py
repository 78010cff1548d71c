"""Reading MCAP recordings with ROS 2 messages: topics, skeletons, frame trees."""

from __future__ import annotations

import logging
import struct
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.errors import InputError, ProtocolError
from hdtfusion.joints import JOINT_SETS, system_of

from .._files import file_path
from . import messages as M
from .cdr import Codec
from .errors import RecordingError
from .records import MAGIC, Cursor, FileSummary, McapFormatError, read_file, read_summary
from .ros2msg import normalize, parse_schema

log = logging.getLogger(__name__)

#: Topics hdtfusion writes; never taken as input skeleton streams.
OUTPUT_PREFIX = "/hdtfusion/"

#: Normalised type names hdtfusion understands, and what it reads them as.
UNDERSTOOD = {
    "hiros_skeleton_msgs/StampedSkeleton": "skeleton",
    "hiros_skeleton_msgs/SkeletonGroup": "skeleton",
    "visualization_msgs/MarkerArray": "skeleton",
    "tf2_msgs/TFMessage": "transforms",
    "hdtfusion_msgs/AlignmentStep": "alignment diagnostics",
    "hdtfusion_msgs/SignalChunk": "signal",
    "hdtfusion_msgs/Indicators": "indicators",
}


@dataclass(frozen=True)
class TopicInfo:
    """One channel of a recording."""

    topic: str
    type: str
    count: int
    start: float  # log time of the first message, Unix seconds (NaN if unknown)
    end: float
    understood: str | None  # what hdtfusion reads it as, or None


def _bag_file(folder):
    """Return the MCAP file of a rosbag2 folder (``metadata.yaml`` beside it), as ``ros2 bag`` takes the folder."""
    if not (folder / "metadata.yaml").is_file():
        raise RecordingError(f"{folder} is a folder, not an MCAP recording (nor a rosbag2 folder: no metadata.yaml)")
    files = sorted(folder.glob("*.mcap"))
    if len(files) == 1:
        return files[0]
    if not files:
        raise RecordingError(f"{folder} is a rosbag2 folder without an .mcap file (another storage, such as sqlite3)")
    names = ", ".join(f.name for f in files)
    raise RecordingError(f"{folder} is a rosbag2 folder split into {len(files)} files: give one of them ({names})")


def open_recording(path) -> tuple:
    """Return the path and the open file, once its first bytes show it is an MCAP file."""
    p = file_path(path, "recording")
    if not p.exists():
        raise InputError(f"No such recording: {p}")
    if p.is_dir():
        p = _bag_file(p)
    f = open(p, "rb")
    head = f.read(len(MAGIC))
    if head != MAGIC:
        f.close()
        if not head:
            raise RecordingError(f"{p} is empty, not an MCAP recording")
        raise RecordingError(
            f"{p} is not an MCAP recording: it starts with {head.hex(' ')}, not the MCAP magic {MAGIC.hex(' ')}"
        )
    f.seek(0)
    return p, f


def iter_raw(path, topics: Iterable[str] | None = None, *, warn: bool = True, strict: bool = False) -> Iterator[tuple]:
    """Yield a recording's records in file order, lazily.

    Yield ``(schema, channel, message)`` records in file order, lazily, one chunk in memory at a
    time (:mod:`~hdtfusion.adapters.mcap_io.records`: every layout the MCAP specification allows).

    A file without its summary (a recording that was killed) is read up to its last complete
    record, with a warning saying so. A chunk whose CRC does not match is skipped with a warning
    that names it, or raises :class:`RecordingError` with ``strict``. Malformed records raise
    :class:`RecordingError` with the file and offset.
    """
    p, f = open_recording(path)
    with f:
        try:
            yield from read_file(f, str(p), topics=_topic_set(topics), strict=strict, warn=warn)
        except McapFormatError as exc:
            raise RecordingError(str(exc)) from None
        except OSError as exc:
            raise RecordingError(f"{p}: cannot be read ({exc})") from exc


def _summary(path) -> FileSummary:
    p, f = open_recording(path)
    with f:
        f.seek(0, 2)
        return read_summary(f, f.tell(), str(p))


def file_info(path) -> dict:
    """Return what ``mcap info`` and ``ros2 bag info`` show of a file beyond its topics.

    ``size_bytes``, ``chunks``, ``compression`` (chunks per compression), ``compressed_bytes`` and
    ``uncompressed_bytes`` of the chunks, ``summary`` (whether the file was closed), and ``recording``
    (hdtfusion's metadata: how it ended, when it started; None for a foreign or killed file).
    """
    p, f = open_recording(path)
    with f:
        f.seek(0, 2)
        size = f.tell()
        summary = read_summary(f, size, str(p))
    compression: dict[str, int] = {}
    for kind, _, _ in summary.chunk_sizes:
        compression[kind] = compression.get(kind, 0) + 1
    return {
        "size_bytes": size,
        "summary": summary.present,
        "chunks": len(summary.chunks),
        "compression": compression,
        "compressed_bytes": sum(c for _, c, _ in summary.chunk_sizes),
        "uncompressed_bytes": sum(u for _, _, u in summary.chunk_sizes),
        "recording": recording_status(path) if summary.present else None,
    }


def has_summary(path) -> bool:
    """Whether a recording ends with a readable summary and footer (a cleanly closed file)."""
    return _summary(path).present


def recording_status(path) -> dict[str, str] | None:
    """How a recording made by hdtfusion ended, from its ``hdtfusion.recording`` metadata.

    Returns the metadata (``ended``: ``"complete"``, ``"interrupted"``, ``"failed: …"`` …;
    ``started_at``, ``ended_at``, ``messages``, ``library``), or None when the file has no summary
    (it was killed, or is still being written) or was not written by hdtfusion.
    """
    from .recorder import RECORDING_METADATA

    return read_metadata(path, RECORDING_METADATA)


def read_metadata(path, name: str) -> dict[str, str] | None:
    """Return the pairs of a recording's Metadata record ``name`` (None: no such record, or no summary).

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    name : str
        The record's name.

    Returns
    -------
    dict of str to str or None
        Its pairs.
    """
    summary = _summary(path)
    hit = summary.metadata.get(name)
    if hit is None:
        return None
    p, f = open_recording(path)
    with f:
        f.seek(hit[0])
        head = f.read(9)
        if len(head) < 9 or head[0] != 0x0C:
            return None
        (n,) = struct.unpack_from("<Q", head, 1)
        try:
            c = Cursor(f.read(min(n, 1 << 20)), f"{p}, metadata at byte {hit[0]}")
            found, meta = c.string(), c.map()
        except McapFormatError as exc:
            log.debug("unreadable metadata: %s", exc)
            return None
        return meta if found == name else None


#: The Metadata record in which a recording says which streams are whose: one pair per operator,
#: the name and a JSON object of the keys of :data:`hdtfusion.operators.OPERATOR_KEYS` but ``name``.
OPERATORS_METADATA = "hdtfusion.operators"


def read_operators(path) -> tuple[hf.Operator, ...]:
    """Return the operators a recording names (:data:`OPERATORS_METADATA`; none when it names none).

    Parameters
    ----------
    path : str or os.PathLike
        The recording.

    Returns
    -------
    tuple of Operator
        In the record's order.
    """
    import json

    meta = read_metadata(path, OPERATORS_METADATA)
    if not meta:
        return ()
    entries = []
    for name, text in meta.items():
        try:
            streams = json.loads(text)
        except ValueError as exc:
            raise RecordingError(f"{path}: the {OPERATORS_METADATA} entry of {name!r} is not JSON: {exc}") from None
        if not isinstance(streams, dict):
            raise RecordingError(f"{path}: the {OPERATORS_METADATA} entry of {name!r} is not a JSON object")
        entries.append({"name": name, **streams})
    try:
        return hf.read_operators(entries, path=str(path), key=OPERATORS_METADATA)
    except hf.ConfigError as exc:
        raise RecordingError(f"{path}: {exc}") from None


def _kind(schema, channel) -> tuple[str, str | None]:
    """Return a channel's type as shown (``Pose (json)`` when not CDR) and what hdtfusion reads it as.

    Only ROS 2 CDR channels of a type hdtfusion knows are read; any other channel of a valid file
    (JSON, protobuf, a schema name that is no ROS type) is listed as such, as ``mcap info`` does.
    """
    name = schema.name if schema else ""
    if channel.message_encoding != "cdr":
        return (f"{name} ({channel.message_encoding})" if name else channel.message_encoding), None
    try:
        return name, UNDERSTOOD.get(normalize(name)) if name else None
    except ProtocolError:  # a schema name that is no ROS 2 type
        return name, None


def topics(path, *, time_ranges: bool = True) -> list[TopicInfo]:
    """Return the topics of a recording, with their types, counts and time ranges.

    The topics of a recording: type, message count, time range (log time, Unix seconds), and
    what hdtfusion reads them as. ``time_ranges=False`` skips the scan the time ranges need (the
    counts then come from the file's summary when it has Statistics and every channel).
    """
    summary = _summary(path)
    if summary.counts is not None and summary.channels and not time_ranges:
        out = []
        for cid, ch in summary.channels.items():
            tname, understood = _kind(summary.schemas.get(ch.schema_id), ch)
            out.append(TopicInfo(ch.topic, tname, int(summary.counts.get(cid, 0)), np.nan, np.nan, understood))
        if sum(summary.counts.values()) == sum(t.count for t in out):  # every channel is in the summary
            return out
    counts: dict[str, list] = {}
    for schema, ch, msg in iter_raw(path):
        c = counts.get(ch.topic)
        if c is None:
            c = counts[ch.topic] = [*_kind(schema, ch), 0, np.inf, -np.inf]
        c[2] += 1
        c[3] = min(c[3], msg.log_time * 1e-9)
        c[4] = max(c[4], msg.log_time * 1e-9)
    for ch in summary.channels.values():  # channels without messages
        if ch.topic not in counts:
            counts[ch.topic] = [*_kind(summary.schemas.get(ch.schema_id), ch), 0, np.nan, np.nan]
    return [TopicInfo(t, v[0], v[2], v[3], v[4], v[1]) for t, v in counts.items()]


def time_span(path) -> tuple[float, float] | None:
    """Return the log times of a recording's first and last messages (Unix seconds).

    From the summary's Statistics when the file has them (no message is read); otherwise from a
    scan of every message (a file cut short, or written without Statistics).

    Parameters
    ----------
    path : str or os.PathLike
        The recording.

    Returns
    -------
    tuple of float, or None
        ``(first, last)``; None when the file holds no message.
    """
    summary = _summary(path)
    if summary.counts is not None:
        return None if summary.span is None else (summary.span[0] * 1e-9, summary.span[1] * 1e-9)
    ranges = [(t.start, t.end) for t in topics(path) if t.count]
    return (min(a for a, _ in ranges), max(b for _, b in ranges)) if ranges else None


class Decoders:
    """Codecs per schema id, built from the schema embedded in the file."""

    def __init__(self) -> None:
        self._by_schema: dict[int, tuple[str, Codec]] = {}
        self._systems: dict[int, str | None] = {}

    def system(self, channel) -> str | None:
        """Return :func:`channel_system` of a channel, looked up once per channel id.

        Parameters
        ----------
        channel : Channel
            A skeleton topic's channel.

        Returns
        -------
        str or None
            The joint system it names, if a known one.
        """
        if channel.id not in self._systems:
            self._systems[channel.id] = channel_system(channel)
        return self._systems[channel.id]

    def get(self, schema) -> tuple[str, Codec]:
        """Return the normalised type name and the codec of a schema."""
        hit = self._by_schema.get(schema.id)
        if hit is None:
            if schema.encoding != "ros2msg":
                raise RecordingError(
                    f"schema {schema.name!r} has encoding {schema.encoding!r}; hdtfusion reads ros2msg"
                )
            t = normalize(schema.name)
            try:
                hit = (t, Codec(parse_schema(schema.name, schema.data)))
            except hf.HdtfusionError:
                raise
            except (UnicodeDecodeError, ValueError, KeyError, IndexError, TypeError, RecursionError) as exc:
                raise RecordingError(f"schema {schema.name!r} cannot be read ({type(exc).__name__}: {exc})") from None
            self._by_schema[schema.id] = hit
        return hit


SYSTEM_KEY = M.SYSTEM_KEY


def channel_system(channel) -> str | None:
    """Return the joint system a skeleton channel names in its metadata (:data:`SYSTEM_KEY`), if it is a known one.

    hdtfusion's recorder writes it for every skeleton topic whose skeletons say their system; a
    foreign recording usually does not, and :func:`hdtfusion.joints.system_of` then guesses.
    """
    name = channel.metadata.get(SYSTEM_KEY) if channel is not None else None
    if name is None:
        return None
    if name not in JOINT_SETS:
        log.warning("%s names the joint system %r, which is not known: guessed from the ids", channel.topic, name)
        return None
    return name


def skeletons_from(
    t: str, codec: Codec, data: bytes, frame_default: str = "", system: str | None = None
) -> list[hf.Skeleton]:
    """Return the skeletons in one message of type ``t`` (normalised name) decoded with ``codec``.

    One for a ``StampedSkeleton``, every body of a ``SkeletonGroup`` or an Azure Kinect
    ``MarkerArray``. A message whose schema lacks a field hdtfusion reads raises
    :class:`~hdtfusion.ProtocolError`.

    Parameters
    ----------
    t : str
        The normalised type name (``hiros_skeleton_msgs/StampedSkeleton``).
    codec : Codec
        The codec of the message's schema.
    data : bytes
        The serialized message.
    frame_default : str
        The frame of a ``MarkerArray`` without markers.
    system : str, optional
        The skeletons' joint system (the channel's, :func:`channel_system`); a ``MarkerArray`` in
        the Azure Kinect driver's layout is ``"kinect"`` unless told otherwise.
    """
    if system is None and t == "visualization_msgs/MarkerArray":
        system = "kinect"
    try:
        return _skeletons_of(t, codec, data, frame_default, system)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        if isinstance(exc, hf.HdtfusionError):
            raise
        raise ProtocolError(
            f"{t}: the message lacks what hdtfusion reads ({type(exc).__name__}: {exc})", data
        ) from None


def _skeletons_of(t: str, codec: Codec, data: bytes, frame_default: str, system: str | None) -> list[hf.Skeleton]:
    if t in ("hiros_skeleton_msgs/StampedSkeleton", "hiros_skeleton_msgs/SkeletonGroup"):
        grouped = t.endswith("SkeletonGroup")
        fast = M.decode_stamped_skeleton_fast(data, grouped=grouped) if standard_layout(codec, t) else None
        if fast is not None:
            out = []
            for stamp, frame, sid, ids, pos, conf, src, *_ in fast:
                use = stamp if stamp > 0 else src
                out.append(hf.Skeleton(ids, pos, use, frame, conf, sid, system=system, check=False))
            return out
        msg = codec.decode(t, data)
        group = msg["skeletons"] if grouped else [msg]
        hdr = msg["header"]
        out = []
        for sk in group:
            st = sk["src_time"]
            stamp = M.stamp_from_ros(st["sec"], st["nanosec"])
            if not grouped:
                hs = hdr["stamp"]
                s2 = M.stamp_from_ros(hs["sec"], hs["nanosec"])
                stamp = s2 if s2 > 0 else stamp
            ids = np.array([m["id"] for m in sk["markers"]], dtype=np.int64)
            pos = np.array([[m["center"]["pose"]["position"][k] for k in "xyz"] for m in sk["markers"]]).reshape(-1, 3)
            conf = np.array([m["confidence"] for m in sk["markers"]], dtype=float)
            frame = hdr["frame_id"] if not grouped else (sk.get("src_frame") or hdr["frame_id"])
            out.append(hf.Skeleton(ids, pos, stamp, frame, conf, skeleton_id=sk["id"], system=system))
        return out
    if t == "visualization_msgs/MarkerArray":
        msg = codec.decode(t, data)
        bodies: dict[int, list] = {}
        stamp, frame = None, frame_default
        for mk in msg["markers"]:
            if mk.get("action", 0) not in (0, 1):
                continue
            body, joint = divmod(int(mk["id"]), 100)
            p = mk["pose"]["position"]
            bodies.setdefault(body, []).append((joint, (p["x"], p["y"], p["z"])))
            if stamp is None:
                hs = mk["header"]["stamp"]
                stamp = M.stamp_from_ros(hs["sec"], hs["nanosec"])
                frame = mk["header"]["frame_id"]
        out = []
        for body, items in sorted(bodies.items()):
            items.sort()
            ids = np.array([j for j, _ in items], dtype=np.int64)
            pos = np.array([xyz for _, xyz in items], dtype=float)
            out.append(hf.Skeleton(ids, pos, stamp or 0.0, frame, skeleton_id=body, system=system))
        return out
    raise RecordingError(f"messages of type {t} are not skeletons")


def defines_as_ours(codec: Codec, ros_name: str, types: tuple[str, ...]) -> bool:
    """Tell whether a schema defines the given types as hdtfusion's definition of ``ros_name`` does.

    What a fast decoder of one of our layouts checks, once per codec, before it reads messages.

    Parameters
    ----------
    codec : Codec
        The codec of the schema embedded in the file.
    ros_name : str
        One of :data:`~hdtfusion.adapters.mcap_io.messages.ROS_NAMES`' values (``pkg/msg/Type``).
    types : tuple of str
        The normalised type names (``pkg/Type``) whose definitions must be ours.

    Returns
    -------
    bool
        Whether every one of ``types`` is defined as ours.
    """
    ref = parse_schema(ros_name, M.schema_for(ros_name))
    return all(codec.defs.get(k) == ref.get(k) for k in types)


#: The types the fast skeleton decoder reads inside a StampedSkeleton or a SkeletonGroup.
_SKELETON_PARTS = (
    "hiros_skeleton_msgs/Marker",
    "hiros_skeleton_msgs/Link",
    "hiros_skeleton_msgs/KinematicState",
    "hiros_skeleton_msgs/Box",
    "geometry_msgs/Pose",
    "std_msgs/Header",
)


def standard_layout(codec: Codec, t: str) -> bool:
    """Tell whether the embedded definitions match the layout the fast decoder assumes (cached per codec)."""
    cached = getattr(codec, "_hdt_standard", None)
    if cached is None:
        own = (t,) if t.endswith("StampedSkeleton") else ()
        cached = defines_as_ours(codec, M.ROS_NAMES["StampedSkeleton"], _SKELETON_PARTS + own)
        codec._hdt_standard = cached  # type: ignore[attr-defined]
    return cached


def _decoded(path, topic: str, kind: str, decode, decoders: Decoders | None = None) -> Iterator:
    """Yield the decoded messages of one topic of a known kind.

    ``decode(type, codec, data, channel)`` of each message of one topic whose type hdtfusion reads as
    ``kind`` (see :data:`UNDERSTOOD`). A missing topic, a topic without a schema or of another kind
    raises :class:`RecordingError`; a message whose bytes do not match its schema is skipped with a
    warning (the first five, then a count). ``decoders`` are the codecs to use (new ones by default).
    """
    if not isinstance(topic, str):
        raise InputError(f"Expected a topic name, got {topic!r}.")
    infos = {t.topic: t for t in topics(path, time_ranges=False)}
    if topic not in infos:
        raise RecordingError(f"{path} has no topic {topic!r}; it has {sorted(infos)}")
    decoders = decoders or Decoders()
    skips = Skips(topic)
    for schema, ch, msg in iter_raw(path, [topic]):
        if schema is None:
            raise RecordingError(f"topic {topic!r} has no schema")
        t, codec = decoders.get(schema)
        if UNDERSTOOD.get(t) != kind:
            raise RecordingError(f"topic {topic!r} has type {schema.name}, which is not a {kind} type")
        try:
            value = decode(t, codec, msg.data, ch)
        except (ProtocolError, InputError) as exc:
            skips.add(msg.log_time, exc)
            continue
        yield value
    skips.close()


class Skips:
    """The messages a reader skips because their bytes do not match their schema.

    The first five are warned about one by one, then :meth:`close` gives the count.
    """

    def __init__(self, topic: str) -> None:
        self.topic, self.count = topic, 0

    def add(self, log_time: int, exc: Exception) -> None:
        """Count a skipped message, warning of the first five."""
        self.count += 1
        if self.count <= 5:
            warnings.warn(
                f"{self.topic}: skipped a message at log time {log_time}: {exc}", RuntimeWarning, stacklevel=4
            )

    def close(self) -> None:
        """Warn of the count, when more than five were skipped."""
        if self.count > 5:
            warnings.warn(f"{self.topic}: skipped {self.count} messages in all", RuntimeWarning, stacklevel=4)


def read_skeletons(path, topic: str, *, skeleton_id: int | None = None) -> Iterator[hf.Skeleton]:
    """Iterate the skeletons of one topic, lazily and in constant memory.

    ``hiros_skeleton_msgs/StampedSkeleton`` gives one skeleton per message, ``SkeletonGroup`` one
    per contained skeleton, and the Azure Kinect driver's ``visualization_msgs/MarkerArray`` one per
    body (marker id = body_id * 100 + joint). ``skeleton_id`` keeps only that body. A message whose
    bytes do not match its schema is skipped with a warning.
    """
    decoders = Decoders()

    def decode(t: str, codec: Codec, data: bytes, ch) -> list[hf.Skeleton]:
        return skeletons_from(t, codec, data, system=decoders.system(ch))

    for skels in _decoded(path, topic, "skeleton", decode, decoders):
        for s in skels:
            if skeleton_id is None or s.skeleton_id == skeleton_id:
                yield s


def signal_from(t: str, codec: Codec, data: bytes) -> dict:
    """Return the fields of one ``SignalChunk`` message (see :func:`read_signals`), checked."""
    m = codec.decode(t, data)
    missing = {"values", "channels", "sensor", "unit", "sample_rate", "stamps", "sensor_stamps_ns", "gaps"} - set(m)
    if missing:
        raise ProtocolError(f"{t}: the message lacks the fields {sorted(missing)}", data)
    values = np.asarray(m["values"], dtype=np.float64)
    ch = int(m["channels"])
    stamps = np.asarray(m["stamps"], dtype=np.float64)
    if ch < 1 or values.size % ch or (ch > 1 and values.size // ch != stamps.size) or (values.size and not stamps.size):
        raise ProtocolError(
            f"{t}: {values.size} values do not make whole samples of {ch} channels for {stamps.size} stamps", data
        )
    return {
        "sensor": m["sensor"],
        "unit": m["unit"],
        "sample_rate": float(m["sample_rate"]),
        "stamps": stamps,
        "values": values.reshape(-1, ch) if ch > 1 else values,
        "sensor_stamps_ns": np.asarray(m["sensor_stamps_ns"], dtype=np.int64),
        "gaps": int(m["gaps"]),
    }


def read_signals(path, topic: str) -> Iterator[dict]:
    """Iterate the ``hdtfusion_msgs/SignalChunk`` messages of one topic, lazily.

    Each is a dict with ``sensor``, ``unit``, ``sample_rate`` (Hz, 0 for events), ``stamps`` (host
    Unix seconds, ``(n,)``), ``values`` (``(n,)``, or ``(n, channels)``), ``sensor_stamps_ns`` (the
    device's own clock, possibly empty) and ``gaps`` (samples lost before this chunk): what
    ``Recorder.write_signal`` was given. A message whose bytes do not match its schema is skipped
    with a warning.
    """
    yield from _decoded(path, topic, "signal", lambda t, codec, data, _ch: signal_from(t, codec, data))


def read_indicators(path, topic: str) -> dict[str, np.ndarray]:
    """Return the ``hdtfusion_msgs/Indicators`` messages of a topic as columns.

    ``stamp`` (host Unix seconds) and one float array per indicator name (NaN where a message lacks the
    name).

    Examples
    --------
    >>> cols = read_indicators("session.mcap", "/hdtfusion/ergonomics")   # doctest: +SKIP
    >>> cols["stamp"], cols["rula_grand"]                                  # doctest: +SKIP
    """
    rows = list(_decoded(path, topic, "indicators", lambda t, codec, data, _ch: _indicators_from(t, codec, data)))
    names: list[str] = []
    for _, row in rows:
        names += [n for n in row if n not in names]
    out = {"stamp": np.array([s for s, _ in rows], dtype=float)}
    for n in names:
        out[n] = np.array([row.get(n, np.nan) for _, row in rows], dtype=float)
    return out


def _indicators_from(t: str, codec: Codec, data: bytes) -> tuple[float, dict[str, float]]:
    m = codec.decode(t, data)
    if not {"header", "names", "values"} <= set(m):
        raise ProtocolError(f"{t}: the message lacks names or values", data)
    names, values = list(m["names"]), np.asarray(m["values"], dtype=float)
    if len(names) != values.size:
        raise ProtocolError(f"{t}: {len(names)} names but {values.size} values", data)
    st = m["header"]["stamp"]
    return M.stamp_from_ros(st["sec"], st["nanosec"]), dict(zip(names, values.tolist()))


def _transform_from(tr: dict) -> hf.Transform:
    t, q = tr["translation"], tr["rotation"]
    return hf.Transform.from_quaternion([q["x"], q["y"], q["z"], q["w"]], [t["x"], t["y"], t["z"]])


def iter_transforms(
    path, topics_: tuple[str, ...] = ("/tf_static", "/tf")
) -> Iterator[tuple[float, str, str, hf.Transform, str]]:
    """Yield ``(stamp, parent, child, T_parent_child, topic)`` from TFMessage topics."""
    present = {t.topic for t in topics(path, time_ranges=False)}
    wanted = [t for t in topics_ if t in present]
    if not wanted:
        return
    decoders = Decoders()
    for schema, ch, msg in iter_raw(path, wanted):
        if schema is None:
            raise RecordingError(f"{path}: topic {ch.topic!r} has no schema")
        t, codec = decoders.get(schema)
        if t != "tf2_msgs/TFMessage":
            continue
        try:
            items = [
                (
                    M.stamp_from_ros(ts["header"]["stamp"]["sec"], ts["header"]["stamp"]["nanosec"]),
                    ts["header"]["frame_id"],
                    ts["child_frame_id"],
                    _transform_from(ts["transform"]),
                    ch.topic,
                )
                for ts in codec.decode(t, msg.data)["transforms"]
            ]
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            if isinstance(exc, hf.HdtfusionError):
                raise RecordingError(f"{path}: a {ch.topic} message at log time {msg.log_time}: {exc}") from exc
            raise RecordingError(
                f"{path}: a {ch.topic} message at log time {msg.log_time} lacks what hdtfusion reads ({exc})"
            ) from None
        yield from items


def read_frame_tree(path, *, include_dynamic: bool = False) -> hf.FrameTree:
    """Return the static transforms of a recording as a frame tree.

    The static transforms of a recording (``/tf_static``; with ``include_dynamic``, also the last
    value of each ``/tf`` edge not already static) as an :class:`hdtfusion.FrameTree`.
    """
    tree = hf.FrameTree()
    static = set()
    dynamic = {}
    for _, parent, child, T, topic in iter_transforms(path):
        if topic == "/tf_static":
            tree.set(parent, child, T)
            static.add(child)
        elif include_dynamic:
            dynamic[(parent, child)] = T
    for (parent, child), T in dynamic.items():
        if child not in static:
            tree.set(parent, child, T)
    return tree


def guess_skeleton_topics(path, reference: str | None = None, moving: str | None = None) -> tuple[str, str]:
    """Return the reference (markerless) and moving (inertial) skeleton topics of a recording.

    Given topics are checked; missing ones are guessed from the joints of the first skeleton
    (Azure Kinect ids 0-31 vs Xsens MVN 1-23). Raises :class:`RecordingError` listing the
    candidates when the guess is ambiguous.
    """
    ref, movs = guess_cell_topics(path, reference, None if moving is None else [moving])
    if len(movs) > 1:
        raise RecordingError(
            f"{path}: cannot tell which skeleton topics to align (inertial candidates {movs}); "
            "name the reference and the moving topic"
        )
    return ref, movs[0]


def guess_cell_topics(path, reference: str | None = None, moving: list[str] | None = None) -> tuple[str, list[str]]:
    """Return the reference skeleton topic and every suit's (inertial) skeleton topic of a recording.

    As :func:`guess_skeleton_topics`, but a recording with several inertial skeleton topics gives
    them all (one per operator's suit, in topic order) unless ``moving`` names them.
    """
    every = topics(path, time_ranges=False)
    infos = [t for t in every if t.understood == "skeleton" and not t.topic.startswith(OUTPUT_PREFIX) and t.count > 0]
    if not infos:  # say what is needed, and what the file has instead
        held = ", ".join(f"{t.topic} ({t.type})" for t in every) or "no topic"
        raise RecordingError(
            f"{path} holds no skeleton topic hdtfusion reads: it reads ROS 2 CDR skeletons "
            f"({', '.join(t for t, k in UNDERSTOOD.items() if k == 'skeleton')}); the file has {held}"
        )
    names = [t.topic for t in infos]
    given = [reference, *(moving or [])]
    for topic, role in zip(given, ["reference", *["moving"] * len(moving or [])]):
        if topic is not None and topic not in names:
            raise RecordingError(f"{path}: no skeleton topic {topic!r} for the {role} stream; skeleton topics: {names}")
    if moving is not None and len(set(moving)) != len(moving):
        raise RecordingError(f"{path}: a moving topic is named twice: {moving}")
    if reference and moving:
        return reference, list(moving)
    kinds: dict[str, list[str]] = {"kinect": [], "xsens": []}
    # Prefer skeleton messages over visualization markers of the same body.
    typed = {t.topic: t.type for t in infos}
    if any("MarkerArray" not in typed[t] for t in names):
        names = [t for t in names if "MarkerArray" not in typed[t] or t in given]
    todo = [t for t in names if t not in given]
    first = first_skeletons(path, todo)
    for t in todo:
        kind = system_of(first[t]) if t in first else None
        if kind in kinds:
            kinds[kind].append(t)
    ref = reference or (kinds["kinect"][0] if len(kinds["kinect"]) == 1 else None)
    movs = list(moving) if moving else sorted(kinds["xsens"])
    if ref is None or not movs:
        raise RecordingError(
            f"{path}: cannot tell which skeleton topics to align (markerless candidates {kinds['kinect']}, "
            f"inertial candidates {kinds['xsens']}); name the reference and the moving topic"
        )
    return ref, movs


def first_skeletons(path, wanted: list[str]) -> dict[str, hf.Skeleton]:
    """Return the first decodable skeleton of each topic in ``wanted`` (one pass, stopping when all are seen)."""
    decoders = Decoders()
    first: dict[str, hf.Skeleton] = {}
    names = _topic_set(wanted) or set()
    if not names:
        return first
    for schema, ch, msg in iter_raw(path, names):
        if ch.topic in first:
            continue
        t, codec = decoders.get(schema)
        try:
            skels = skeletons_from(t, codec, msg.data, system=decoders.system(ch))
        except (hf.ProtocolError, hf.InputError):
            continue
        if skels:
            first[ch.topic] = skels[0]
        if len(first) == len(names):
            break
    return first


def _topic_set(topics: Any) -> set[str] | None:
    """Return the topic names asked for as a set (None: every topic); an InputError for other values."""
    if topics is None:
        return None
    if isinstance(topics, str):
        return {topics}
    try:
        wanted = set(topics)
    except TypeError:
        raise InputError(f"Expected topic names, got {topics!r}.") from None
    if not all(isinstance(t, str) for t in wanted):
        raise InputError(f"Expected topic names (strings), got {sorted(map(repr, wanted))}.")
    return wanted


def topic_list(topics: Any) -> list[str]:
    """Return topic names in the order given, each once (a single name as a list of one), checked."""
    if isinstance(topics, str):
        return [topics]
    _topic_set(topics)  # its error for anything that is not names
    return list(dict.fromkeys(topics))
