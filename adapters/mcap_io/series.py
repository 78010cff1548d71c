"""A whole skeleton topic as arrays: :func:`read_skeleton_series`.

``read_skeletons`` gives one :class:`~hdtfusion.Skeleton` per message; an offline job that wants
arrays pays for a Python object per frame. :func:`read_skeleton_series` reads the topic into
``stamps (T,)``, ``positions (T, J, 3)`` and ``confidence (T, J)`` directly. Consecutive
``StampedSkeleton`` messages with the same layout (the same byte length, frame id, marker count and
marker-name lengths: every message of a recording hdtfusion writes, as long as the same joints are
known) are decoded together: their bytes are stacked into one array and each field is read with
one numpy index over the whole batch, at the offsets the fast decoder finds in the first message
of the batch. Messages of another layout, or of another type (``SkeletonGroup``, the Azure Kinect
``MarkerArray``), go through :func:`read_skeletons`' decoder one by one. Both paths give the same
arrays (tests/test_mcap_io.py holds them equal over random layouts).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.checks import MAX_COORDINATE, beyond_coordinates
from hdtfusion.errors import InputError, ProtocolError
from hdtfusion.joints import guess_system
from hdtfusion.series import SkeletonSeries

from . import messages as M
from .reader import (
    UNDERSTOOD,
    Decoders,
    RecordingError,
    Skips,
    iter_raw,
    skeletons_from,
    standard_layout,
    topic_list,
    topics,
)

__all__ = ["SeriesBuilder", "SkeletonSeries", "Streams", "join_series", "read_skeleton_series", "read_streams"]

#: Messages decoded together at most (bounds the memory of a batch to about this many messages).
BATCH = 4096


def read_skeleton_series(path: Any, topic: str) -> SkeletonSeries:
    """Every skeleton of one topic as arrays (see the module).

    Raises :class:`RecordingError` for a missing topic or one that holds no skeletons; a message whose
    bytes do not match its schema is skipped with a warning, as :func:`read_skeletons` does.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    topic : str
        A skeleton topic.

    Returns
    -------
    SkeletonSeries
        Its skeletons as arrays.
    """
    return read_streams(path, skeletons=[topic]).skeletons[topic]


@dataclass(frozen=True)
class Streams:
    """What :func:`read_streams` read: skeleton topics as series, signal topics as their chunks."""

    skeletons: dict[str, SkeletonSeries]
    signals: dict[str, list[dict]]


def read_streams(path: Any, *, skeletons: Any = (), signals: Any = ()) -> Streams:
    """Read skeleton topics as arrays and signal topics' chunks, in one pass over the recording.

    An analysis of several topics (the ergonomics of the inertial skeleton, the HRV and EDA of the
    signals) decompresses the file once instead of once a topic. A skeleton topic is what
    :func:`read_skeleton_series` gives, a signal topic the list of what ``read_signals`` yields.
    Raises :class:`RecordingError` for a missing topic, one of another kind, or a skeleton topic
    that holds no skeleton; a message whose bytes do not match its schema is skipped with a warning.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    skeletons, signals : sequence of str
        The topics of each kind.

    Returns
    -------
    Streams
        As above.
    """
    from .signal_batch import SignalBuilder

    skeletons, signals = topic_list(skeletons), topic_list(signals)
    kinds = {**{t: "signal" for t in signals}, **{t: "skeleton" for t in skeletons}}
    infos = {t.topic: t for t in topics(path, time_ranges=False)}
    for topic in kinds:
        if topic not in infos:
            raise RecordingError(f"{path} has no topic {topic!r}; it has {sorted(infos)}")
    decoders = Decoders()
    builders = {t: SeriesBuilder(t) for t in skeletons}
    chunks = {t: SignalBuilder(t) for t in signals}
    checked: set[int] = set()  # the channels whose type was checked
    for schema, ch, msg in iter_raw(path, list(kinds)):
        topic = ch.topic
        if schema is None:
            raise RecordingError(f"topic {topic!r} has no schema")
        t, codec = decoders.get(schema)
        if ch.id not in checked:
            if UNDERSTOOD.get(t) != kinds[topic]:
                raise RecordingError(f"topic {topic!r} has type {schema.name}, which is not a {kinds[topic]} type")
            checked.add(ch.id)
        if topic in builders:
            builders[topic].add(t, codec, bytes(msg.data), msg.log_time, system=decoders.system(ch))
            continue
        chunks[topic].add(t, codec, msg.data, msg.log_time)
    return Streams({t: b.series(path) for t, b in builders.items()}, {t: c.close() for t, c in chunks.items()})


class SeriesBuilder:
    """Collects one skeleton topic's messages, in file order, into a :class:`SkeletonSeries`.

    Consecutive messages of one layout decoded together, the others one by one (the module says how).
    :func:`read_skeleton_series` and the ``align`` job (which copies every message in the same pass)
    both build with it.
    """

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self._parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # (stamps, ids, pos, conf)
        self._frames: list[str] = []
        self._batch: list[bytes] = []
        self._key: tuple | None = None
        self._skips = Skips(topic)
        self._first_frame: str | None = None  # the first message's frame id, once one has come
        self._odd = 0  # joint positions that are not positions (an infinity, beyond ±1e100): read as missing
        #: The joint system the messages' channel names (the first said), None while none has.
        self.system: str | None = None

    def add(self, t: str, codec: Any, data: bytes, log_time: int, system: str | None = None) -> None:
        """Add one message (batched when it has the standard layout).

        One message of normalised type ``t`` (decoded with ``codec`` when it is not of the
        batched layout), of a channel that names ``system``; one whose bytes do not match is
        counted and warned about at the end.

        Parameters
        ----------
        t : str
            The message's normalised type.
        codec : Codec
            Its schema's codec.
        data : bytes
            The message.
        log_time : int
            Its log time, ns (named by a warning).
        system : str, optional
            The joint system its channel names.
        """
        self.system = self.system or system
        if t == "hiros_skeleton_msgs/StampedSkeleton" and standard_layout(codec, t):
            k = _layout_key(data)
            if k is not None:
                if k != self._key or len(self._batch) >= BATCH:
                    self._flush()
                    self._key = k
                self._batch.append(data)
                return
        self._flush()
        self._key = None
        try:
            skels = skeletons_from(t, codec, data, system=self.system)
        except (ProtocolError, InputError) as exc:
            self._skips.add(log_time, exc)
            return
        for s in skels:
            self._parts.append(_rows([s]))
            self._frames.append(s.frame_id)

    def _flush(self) -> None:
        if self._batch:
            self._parts.append(_batch(self._batch, self._frames))
            self._batch.clear()

    def series(self, path: Any = "") -> SkeletonSeries:
        """Return the series of what was added, and empty the builder; :class:`RecordingError` when it holds none.

        Parameters
        ----------
        path : str or os.PathLike
            The recording, named by the error.

        Returns
        -------
        SkeletonSeries
            The series.
        """
        got = self.take()
        self.close()
        if got is None:
            raise RecordingError(f"{path}: {self.topic} holds no skeleton")
        return got

    def close(self) -> None:
        """Warn, once, of the messages left out and of the joint positions read as missing."""
        self._skips.close()
        if self._odd:
            warnings.warn(
                f"{self.topic}: {self._odd} joint position(s) held an infinity or a value beyond ±1e100 m "
                "(not a position): read as missing joints",
                RuntimeWarning,
                stacklevel=3,
            )
            self._odd = 0

    def take(self) -> SkeletonSeries | None:
        """Return the series of what was added since the last take (None if nothing), and forget it.

        A recording read in windows: each window's frames once, the memory of one window. The
        frame id is the first message's, for every window.

        Returns
        -------
        SkeletonSeries or None
            As above.
        """
        self._flush()
        if not self._parts:
            return None
        if self._first_frame is None and self._frames:
            self._first_frame = self._frames[0]
        self._frames.clear()
        got = _assemble(self._parts, self._first_frame or "", self.system)
        if beyond_coordinates(got.positions):  # what a damaged or foreign recording's bytes decode to
            odd = (np.abs(got.positions) > MAX_COORDINATE).any(axis=-1)  # NaN compares false
            self._odd += int(odd.sum())
            got.positions[odd] = np.nan  # a missing joint, as the fit counts it (fit.finite_rows)
        return got

    @property
    def skipped(self) -> int:
        """Messages left out because their bytes did not match their schema."""
        return self._skips.count


def _layout_key(data: bytes) -> tuple | None:
    """Return what two messages of one layout share for sure.

    What two messages of one layout share for sure: their length and frame id.

    The rest of the structure (the source frame's length, the marker count, the marker-name lengths) is
    checked over the whole batch when it is decoded.
    """
    if len(data) < 16:
        return None
    n = int.from_bytes(data[12:16], "little")  # the frame id's length
    return (len(data), data[12 : 16 + n])


def _batch(datas: list[bytes], frames: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Decode messages of one layout together (falling back to one by one if they differ)."""
    first = M.decode_stamped_skeleton_fast(datas[0])
    if first is None or len(first) != 1:
        return _rows([s for d in datas for s in _one(d)], frames)
    _, frame, _, _, _, _, _, c, pos_idx, w, src_at = first[0]
    L = len(datas[0])
    B = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), L)[:, 4:]
    words = np.ascontiguousarray(B[:, : (L - 4) // 4 * 4]).view("<i4")
    doubles = np.ascontiguousarray(B[:, : (L - 4) // 8 * 8]).view("<f8")
    structure = [src_at // 4 + 2]  # the source frame's length
    if w.size:
        structure += [int(w[0]) - 1, *(w + 1).tolist()]  # the marker count, each marker name's length
    if (words[:, structure] != words[:1, structure]).any():  # another layout in the batch: one by one
        return _rows([s for d in datas for s in _one(d)], frames)
    sec, nsec = words[:, 0].astype(np.float64), words[:, 1].view("<u4").astype(np.float64)
    s_sec = words[:, src_at // 4].astype(np.float64)
    s_nsec = words[:, src_at // 4 + 1].view("<u4").astype(np.float64)
    stamps = sec + nsec * 1e-9
    stamps = np.where(stamps > 0, stamps, s_sec + s_nsec * 1e-9)  # as read_skeletons: the header's, else src
    frames.extend([frame] * len(datas))
    ids = words[:, w]
    if (ids == ids[:1]).all():  # the usual case: one joint list for the batch, held once
        ids = np.broadcast_to(ids[:1].astype(np.int64), ids.shape)
    else:
        ids = ids.astype(np.int64)
    return stamps, ids, doubles[:, pos_idx], doubles[:, c]


def _one(data: bytes) -> list[hf.Skeleton]:
    fast = M.decode_stamped_skeleton_fast(data)
    return [
        hf.Skeleton(ids, pos, st if st > 0 else src, frame, conf, sid, check=False)
        for st, frame, sid, ids, pos, conf, src, *_ in fast or []
    ]


def _rows(skels: list[hf.Skeleton], frames: list[str] | None = None) -> tuple:
    """Skeletons as a part (one row each; joints of every row padded to the widest with id -1)."""
    n = max((len(s) for s in skels), default=0)
    ids = np.full((len(skels), n), -1, dtype=np.int64)
    pos = np.full((len(skels), n, 3), np.nan)
    conf = np.full((len(skels), n), np.nan)
    for k, s in enumerate(skels):
        ids[k, : len(s)] = s.ids
        pos[k, : len(s)] = s.positions
        if s.confidences is not None:
            conf[k, : len(s)] = s.confidences
        if frames is not None:
            frames.append(s.frame_id)
    return np.array([s.stamp for s in skels], dtype=np.float64), ids, pos, conf


def _assemble(parts: list[tuple], frame_id: str, system: str | None) -> SkeletonSeries:
    """Join the parts into one series, emptying ``parts`` as it goes (the memory of one copy, not two)."""
    union = np.unique(np.concatenate([np.unique(p[1][p[1] >= 0]) for p in parts]))
    T = sum(p[0].size for p in parts)
    stamps = np.empty(T)
    positions = np.full((T, union.size, 3), np.nan)
    confidence = np.full((T, union.size), np.nan)
    row = 0
    parts.reverse()
    while parts:
        st, ids, pos, conf = parts.pop()
        m = st.size
        stamps[row : row + m] = st
        if m and ids.strides[0] == 0:  # one joint list for every row of the part
            valid = ids[0] >= 0
            cols = np.searchsorted(union, ids[0][valid])
            positions[row : row + m, cols] = pos[:, valid]
            confidence[row : row + m, cols] = conf[:, valid]
        else:
            valid = ids >= 0
            cols = np.searchsorted(union, np.where(valid, ids, union[0]))
            r = np.broadcast_to(np.arange(row, row + m)[:, None], ids.shape)
            positions[r[valid], cols[valid]] = pos[valid]
            confidence[r[valid], cols[valid]] = conf[valid]
        row += m
    if T > 1 and not (stamps[1:] >= stamps[:-1]).all():  # in the order of the stamps (a copy only then)
        order = np.argsort(stamps, kind="stable")
        stamps, positions, confidence = stamps[order], positions[order], confidence[order]
    return SkeletonSeries(stamps, union, positions, confidence, frame_id, system or guess_system(union.tolist()))


def join_series(pieces: list[SkeletonSeries]) -> SkeletonSeries:
    """Join series of one topic, in order, over the union of their joints (a joint one lacks is NaN).

    Parameters
    ----------
    pieces : list of SkeletonSeries
        At least one.

    Returns
    -------
    SkeletonSeries
        The frames of all, in stamp order; the first piece's frame id and system.
    """
    if len(pieces) == 1:
        return pieces[0]
    parts = [(p.stamps, np.broadcast_to(p.ids, (len(p), p.ids.size)), p.positions, p.confidence) for p in pieces]
    return _assemble(parts, pieces[0].frame_id, pieces[0].system)
