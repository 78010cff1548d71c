"""The typed messages hdtfusion writes, over any transport that takes serialized messages.

:class:`MessageWriter` encodes skeletons, transforms, alignment steps, markers, signals, indicators
and diagnostics into ROS 2 CDR once, the same bytes for an MCAP recording
(:class:`~hdtfusion.adapters.mcap_io.Recorder`) and for a DDS topic (the ``ros2`` adapter's
publisher); a subclass says where the bytes go by implementing :meth:`MessageWriter.write`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.errors import InputError

from . import messages as M
from .cdr import Codec
from .ros2msg import parse_schema

_CODECS: dict[str, Codec] = {}


def codec_for(ros_type: str) -> Codec:
    """Return the codec of one of hdtfusion's message types, built once per process.

    The types are named ``pkg/msg/Type``; each codec is built from the type's definition.
    """
    hit = _CODECS.get(ros_type)
    if hit is None:
        hit = _CODECS[ros_type] = Codec(parse_schema(ros_type, M.schema_for(ros_type)))
    return hit


class MessageWriter:
    """Encode hdtfusion's messages and hand each to :meth:`write` with its topic and ROS 2 type."""

    def __init__(self) -> None:
        self._skeleton_encoder = M.SkeletonEncoder()
        #: Per topic, what its channel says of itself (the skeletons' ``joint_system``), for a
        #: transport that has channel metadata (MCAP); it is set before the topic's first message.
        self.topic_metadata: dict[str, dict[str, str]] = {}

    def _describe_skeletons(self, topic: str, system: str | None) -> None:
        if system is not None and topic not in self.topic_metadata:
            self.topic_metadata[topic] = {M.SYSTEM_KEY: system}

    def write(self, topic: str, ros_type: str, data: bytes, log_time: float) -> None:
        """Send one serialized message (CDR with its encapsulation header); ``log_time`` in Unix seconds."""
        raise NotImplementedError

    def write_many(self, topic: str, ros_type: str, datas: list[bytes], log_times: list[float]) -> None:
        """:meth:`write` of each message in turn (a transport may do it faster)."""
        for data, t in zip(datas, log_times):
            self.write(topic, ros_type, data, t)

    def write_skeletons(
        self,
        topic: str,
        stamps: np.ndarray,
        frame_id: str,
        ids: np.ndarray,
        positions: np.ndarray,
        confidences: np.ndarray | None = None,
        system: str | None = None,
    ) -> None:
        """Write a skeleton series, one message per row, encoded together.

        :meth:`write_skeleton` of every row of ``positions (T, J, 3)`` (NaN: a joint the frame does
        not have), logged at its stamp: the same messages, encoded together.

        Parameters
        ----------
        topic : str
            The topic.
        stamps : array (T,)
            Unix seconds, the messages' stamps and log times.
        frame_id : str
            The frame of every row.
        ids : array (J,)
            The joint ids of the columns.
        positions : array (T, J, 3)
            Metres; NaN where a frame lacks the joint.
        confidences : array (T, J), optional
            Per-joint confidences.
        system : str, optional
            The joint system, written to the topic's channel (``joint_system``).
        """
        self._describe_skeletons(topic, system)
        enc, step = self._skeleton_encoder, self._skeleton_encoder.BLOCK
        st = np.asarray(stamps, dtype=float)
        for k in range(0, len(st), step):  # a block at a time: the messages of one block in memory
            rows = slice(k, k + step)
            c = None if confidences is None else confidences[rows]
            datas = enc.encode_many(st[rows], frame_id, ids, positions[rows], c)
            self.write_many(topic, M.ROS_NAMES["StampedSkeleton"], datas, st[rows].tolist())

    def codec(self, ros_type: str) -> Codec:
        """Return the codec of one of hdtfusion's message types (:func:`codec_for`)."""
        return codec_for(ros_type)

    def write_message(self, topic: str, ros_type: str, value: dict, log_time: float) -> None:
        """Encode a dict with the type's definition and write it."""
        self.write(topic, ros_type, self.codec(ros_type).encode(_plain(ros_type), value), log_time)

    # --- typed helpers ------------------------------------------------------------------------
    def write_skeleton(self, topic: str, skeleton: hf.Skeleton, log_time: float | None = None) -> None:
        """Write a ``hiros_skeleton_msgs/msg/StampedSkeleton`` (one marker per known joint).

        The skeleton's system, when it says one, goes to the topic's channel (``joint_system``).
        """
        if not isinstance(skeleton, hf.Skeleton):
            raise InputError(f"Expected an hdtfusion.Skeleton, got {type(skeleton).__name__}.")
        self._describe_skeletons(topic, skeleton.system)
        data = self._skeleton_encoder.encode(
            skeleton.stamp,
            skeleton.frame_id,
            skeleton.ids,
            skeleton.positions,
            skeleton.confidences,
            skeleton.skeleton_id,
        )
        self.write(topic, M.ROS_NAMES["StampedSkeleton"], data, skeleton.stamp if log_time is None else log_time)

    def write_transforms(
        self,
        transforms: list[tuple[str, str, hf.Transform]],
        stamp: float,
        *,
        static: bool = False,
        log_time: float | None = None,
    ) -> None:
        """Write a ``tf2_msgs/msg/TFMessage`` on ``/tf`` (or ``/tf_static``).

        A ``tf2_msgs/msg/TFMessage`` on ``/tf`` (or ``/tf_static``): ``(parent, child, T_parent_child)``.
        """
        try:
            items = [(p, c, T.translation.tolist(), T.as_quat_tuple()) for p, c, T in transforms]
        except (TypeError, ValueError, AttributeError):
            raise InputError("Expected `transforms` as (parent, child, hdtfusion.Transform) triples.") from None
        if not all(isinstance(p, str) and p and isinstance(c, str) and c for p, c, *_ in items):
            raise InputError("Expected every transform's parent and child frames as non-empty strings.")
        self.write(
            "/tf_static" if static else "/tf",
            M.ROS_NAMES["TFMessage"],
            M.encode_tf_message(stamp, items),
            stamp if log_time is None else log_time,
        )

    def write_alignment_step(self, topic: str, step: Any, frame_id: str, log_time: float | None = None) -> None:
        """Write an ``hdtfusion_msgs/msg/AlignmentStep`` with a step's diagnostics.

        A transform the step lacks is written as NaN.
        """

        def tq(T):
            return (math.nan,) * 7 if T is None else (*T.translation.tolist(), *T.as_quat_tuple())

        data = M.encode_alignment_step(
            step.stamp,
            frame_id,
            step.skipped,
            float(step.rms),
            int(step.n_rotation_pairs),
            int(step.n_clusters),
            bool(step.flipped),
            float(step.skew),
            tq(step.frame_transform),
            tq(step.transform),
        )
        self.write(topic, M.ROS_NAMES["AlignmentStep"], data, step.stamp if log_time is None else log_time)

    def write_skeleton_markers(
        self,
        topic: str,
        skeleton: hf.Skeleton,
        bones,
        *,
        ns: str,
        color=(1, 1, 1, 1),
        log_time: float | None = None,
        lifetime: float = 0.25,
    ) -> None:
        """Write a ``visualization_msgs/msg/MarkerArray`` for Foxglove's and RViz's 3D views.

        The joints as a SPHERE_LIST and the bones as a LINE_LIST: :meth:`write_skeletons_markers`
        of one frame.
        """
        self.write_skeletons_markers(
            topic,
            np.array([skeleton.stamp]),
            skeleton.frame_id,
            skeleton.ids,
            skeleton.positions[None],
            bones,
            ns=ns,
            color=color,
            lifetime=lifetime,
            log_times=None if log_time is None else [log_time],
        )

    def write_skeletons_markers(
        self,
        topic: str,
        stamps: np.ndarray,
        frame_id: str,
        ids: np.ndarray,
        positions: np.ndarray,
        bones,
        *,
        ns: str,
        color=(1, 1, 1, 1),
        lifetime: float = 0.25,
        log_times: list[float] | None = None,
    ) -> None:
        """Write a MarkerArray of the joints and the bones per frame, in columns.

        The frames that know the same joints are encoded together.

        Parameters
        ----------
        topic : str
            The topic.
        stamps : ndarray, shape (T,)
            The frames' stamps, Unix seconds (and their log times unless ``log_times``).
        frame_id : str
            The frame of every row.
        ids : ndarray, shape (J,)
            The joint ids of the columns.
        positions : ndarray, shape (T, J, 3)
            Metres; NaN where a frame lacks the joint (neither drawn nor joined).
        bones : iterable of (int, int)
            The joint-id pairs drawn as lines.
        ns : str
            The markers' namespace.
        color : tuple of 4 float
            RGBA in [0, 1].
        lifetime : float
            Seconds a viewer keeps the markers.
        log_times : list of float, optional
            The messages' log times.
        """
        st = np.asarray(stamps, dtype=float)
        known = np.isfinite(positions).all(axis=2)
        row = {int(j): k for k, j in enumerate(np.asarray(ids).tolist())}
        pairs = [(row[a], row[b]) for a, b in bones if a in row and b in row]
        spec = (
            (frame_id, ns, 0, 7, (0.05, 0.05, 0.05), tuple(map(float, color)), float(lifetime)),
            (frame_id, ns, 1, 5, (0.015, 0.0, 0.0), tuple(map(float, color)), float(lifetime)),
        )
        datas: list[bytes] = [b""] * len(st)
        masks, group = np.unique(known, axis=0, return_inverse=True)
        for g, mask in enumerate(masks):
            rows = np.flatnonzero(group.reshape(-1) == g)
            seg = np.array([k for a, b in pairs if mask[a] and mask[b] for k in (a, b)], dtype=np.int64)
            frames = positions[rows]
            joints = frames[:, mask]
            lines = frames[:, seg] if seg.size else np.empty((len(rows), 0, 3))
            for i, data in zip(
                rows.tolist(), M.encode_marker_arrays(np.repeat(st[rows, None], 2, 1), spec, [joints, lines])
            ):
                datas[i] = data
        self.write_many(topic, M.ROS_NAMES["MarkerArray"], datas, st.tolist() if log_times is None else list(log_times))

    def write_signal(
        self,
        topic: str,
        *,
        sensor: str,
        unit: str,
        sample_rate: float,
        stamps,
        values,
        sensor_stamps_ns=None,
        gaps: int = 0,
        frame_id: str = "",
        log_time: float | None = None,
    ) -> None:
        """Write an ``hdtfusion_msgs/msg/SignalChunk`` of samples at host stamps.

        The samples ``values`` are ``(n,)`` or ``(n, channels)``.
        """
        st, vals, rate = _signal_arrays(stamps, values, sample_rate)
        channels = 1 if vals.ndim == 1 else vals.shape[1]
        first = float(st[0]) if st.size else time.time()
        sec, nsec = M.stamp_to_ros(first)
        value = {
            "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame_id},
            "sensor": sensor,
            "unit": unit,
            "sample_rate": rate,
            "channels": channels,
            "stamps": st,
            "values": vals.ravel(),
            "sensor_stamps_ns": np.asarray(sensor_stamps_ns if sensor_stamps_ns is not None else [], dtype=np.int64),
            "gaps": int(gaps),
        }
        self.write_message(topic, M.ROS_NAMES["SignalChunk"], value, first if log_time is None else log_time)

    def write_indicators(
        self, topic: str, stamp: float, names, values, *, source: str = "", frame_id: str = ""
    ) -> None:
        """Write an ``hdtfusion_msgs/Indicators`` of named values at host time ``stamp``.

        The values are floats, NaN allowed.
        """
        names = [str(n) for n in names]
        vals = np.asarray(values, dtype=float).ravel()
        if vals.size != len(names):
            raise InputError(f"Expected one value per name ({len(names)}), got {vals.size}.")
        sec, nsec = M.stamp_to_ros(stamp)
        value = {
            "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame_id},
            "source": source,
            "names": names,
            "values": vals,
        }
        self.write_message(topic, M.ROS_NAMES["Indicators"], value, stamp)

    def write_diagnostics(self, topic: str, stamp: float, statuses) -> None:
        """Write a ``diagnostic_msgs/msg/DiagnosticArray``.

        ``statuses`` are ``(level, name, message, {key: value})`` with level 0 OK, 1 WARN, 2 ERROR, 3 STALE.
        """
        sec, nsec = M.stamp_to_ros(stamp)
        status = []
        for level, name, message, values in statuses:
            if level not in (0, 1, 2, 3):
                raise InputError(f"Expected a diagnostic level in 0-3, got {level!r}.")
            status.append(
                {
                    "level": level,
                    "name": str(name),
                    "message": str(message),
                    "hardware_id": "",
                    "values": [{"key": str(k), "value": str(v)} for k, v in values.items()],
                }
            )
        value = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""}, "status": status}
        self.write_message(topic, M.ROS_NAMES["DiagnosticArray"], value, stamp)


def _plain(ros_type: str) -> str:
    pkg, _, t = ros_type.partition("/msg/")
    return f"{pkg}/{t}" if t else ros_type


def _signal_arrays(stamps: Any, values: Any, sample_rate: Any) -> tuple[np.ndarray, np.ndarray, float]:
    """Check a signal chunk's stamps ``(n,)``, values ``(n,)`` or ``(n, channels)`` and rate."""
    try:
        st = np.asarray(stamps, dtype=float)
        vals = np.asarray(values, dtype=float)
        rate = float(sample_rate)
    except (TypeError, ValueError, OverflowError):
        raise InputError(
            f"Expected numeric stamps, values and rate, got {type(stamps).__name__}, {type(values).__name__}, "
            f"{sample_rate!r}."
        ) from None
    if st.ndim != 1 or vals.ndim not in (1, 2):
        raise InputError(f"Expected stamps (n,) and values (n,) or (n, channels), got {st.shape} and {vals.shape}.")
    if not np.isfinite(st).all():
        raise InputError("Expected finite stamps.")
    if not (math.isfinite(rate) and rate >= 0):
        raise InputError(f"Expected `sample_rate` to be a finite number >= 0 (0: irregular), got {sample_rate!r}.")
    return st, vals, rate
