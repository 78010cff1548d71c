"""Writing MCAP recordings with ROS 2 messages, crash-safe."""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.errors import InputError

from . import messages as M
from .cdr import Codec
from .ros2msg import parse_schema
from .writer import McapWriter

#: RGBA colours of the markers hdtfusion writes, by stream.
COLORS = {
    "markerless": (0.2, 0.8, 0.2, 1.0),
    "inertial": (0.9, 0.3, 0.2, 1.0),
    "aligned": (0.2, 0.4, 1.0, 1.0),
}


#: The name of the Metadata record that says how a recording ended.
RECORDING_METADATA = "hdtfusion.recording"


def _utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _ns(stamp: float) -> int:
    return round(stamp * 1e9)


class Recorder:
    """Write an MCAP file with ROS 2 (``ros2msg`` + CDR) messages that ``ros2 bag`` and Foxglove read.

    Use as a context manager. The file stays readable if the process dies: zstd chunks are closed
    and flushed at least every ``flush_interval`` seconds (wall clock) and whenever they reach
    ``chunk_size`` bytes, so a recording killed mid-way is readable up to its last complete chunk
    (:func:`~hdtfusion.adapters.mcap_io.read_skeletons` reads such files with a warning). Leaving the
    ``with`` block, by an exception or Ctrl-C (and SIGTERM, turned into KeyboardInterrupt while the
    recorder is open in the main thread), writes the summary and closes the file cleanly.

    Parameters
    ----------
    path : str or Path
        The file to create (overwritten).
    chunk_size : int
        Bytes of messages per chunk before it is compressed and written.
    flush_interval : float
        Seconds between forced chunk flushes.
    compression : {"zstd", "lz4", "none"}
    """

    def __init__(
        self,
        path,
        *,
        chunk_size: int = 512 * 1024,
        flush_interval: float = 1.0,
        compression: str = "zstd",
        library: str = f"hdtfusion {hf.__version__}",
    ) -> None:
        if compression not in ("zstd", "lz4", "none"):
            raise InputError(f"Expected compression in ['lz4', 'none', 'zstd'], got {compression!r}.")
        self.path = Path(path)
        self._file = open(self.path, "wb")
        try:
            self._writer = McapWriter(self._file, chunk_size=chunk_size, compression=compression)
            self._writer.start(profile="ros2", library=library)
        except BaseException:
            self._file.close()  # no handle left open when the writer cannot be built
            raise
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._codecs: dict[str, Codec] = {}
        self._seq: dict[int, int] = {}
        self._flush_interval = float(flush_interval)
        self._last_flush = time.monotonic()
        self._closed = False
        self._skeleton_encoder = M.SkeletonEncoder()
        self._old_handlers: dict[int, Any] = {}
        self._lock = threading.Lock()
        self._busy = False  # inside a write: a signal waits for its end
        self._signal: int | None = None
        self._stop = threading.Event()
        self._timer: threading.Thread | None = None
        self._library = library
        self._started = _utc_now()
        self.count = 0

    # --- context ------------------------------------------------------------------------------
    def __enter__(self) -> Recorder:
        """Start the flush timer, and (in the main thread) turn SIGTERM, SIGHUP and a default Ctrl-C
        into a KeyboardInterrupt raised only between writes, never inside one."""
        if threading.current_thread() is threading.main_thread():
            wanted = [signal.SIGTERM]
            if hasattr(signal, "SIGHUP"):
                wanted.append(signal.SIGHUP)
            if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # (asyncio keeps its own)
                wanted.append(signal.SIGINT)
            for sig in wanted:
                try:
                    self._old_handlers[sig] = signal.signal(sig, self._on_signal)
                except ValueError:  # pragma: no cover - not in the main interpreter
                    pass
        self._start_timer()
        return self

    def _on_signal(self, signum: int, frame: Any) -> None:
        # Inside a write the bytes, counters and indexes must stay consistent: note the signal and
        # raise when the write is done; between writes, raise now.
        self._signal = signum
        if not self._busy:
            self._signal = None
            raise KeyboardInterrupt

    def _check_signal(self) -> None:
        if self._signal is not None:
            self._signal = None
            raise KeyboardInterrupt

    def _start_timer(self) -> None:
        """Flush every ``flush_interval`` seconds even when no writes come (a daemon thread)."""
        if self._timer is not None or self._flush_interval <= 0:
            return

        def run() -> None:
            while not self._stop.wait(self._flush_interval):
                with self._lock:
                    if self._closed:
                        return
                    if self._writer.pending and time.monotonic() - self._last_flush >= self._flush_interval:
                        self._writer.flush()
                        self._last_flush = time.monotonic()

        self._timer = threading.Thread(target=run, name=f"flush {self.path.name}", daemon=True)
        self._timer.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            ended = "complete"
        elif issubclass(exc_type, KeyboardInterrupt):
            ended = "interrupted"
        else:
            ended = f"failed: {exc_type.__name__}: {exc}"
        self.close(ended=ended)

    def close(self, ended: str = "complete", *, started_at: str | None = None) -> None:
        """Write how the recording ended (see the class), the summary, and close the file
        (idempotent: only the first call writes). Restores the signal handlers ``with`` replaced.
        ``started_at`` (ISO 8601, UTC) replaces the time the recorder was opened: a copy says when
        its source started."""
        self._busy = True  # a signal now waits until the file is closed
        try:
            self._stop.set()
            with self._lock:
                if not self._closed:
                    self._closed = True
                    try:
                        self._writer.add_metadata(
                            RECORDING_METADATA,
                            {
                                "ended": str(ended),
                                "started_at": started_at or self._started,
                                "ended_at": _utc_now(),
                                "messages": str(self.count),
                                "library": self._library,
                            },
                        )
                        self._writer.finish()
                    finally:
                        self._file.close()
        finally:
            self._busy = False
            for sig, old in self._old_handlers.items():
                signal.signal(sig, old)
            self._old_handlers.clear()
        self._check_signal()

    def flush(self) -> None:
        """Close the current chunk and push it to the operating system."""
        self._busy = True
        try:
            with self._lock:
                self._writer.flush()
                self._last_flush = time.monotonic()
        finally:
            self._busy = False
        self._check_signal()

    # --- channels ------------------------------------------------------------------------------
    def _channel(self, topic: str, ros_type: str, schema: bytes | None = None, encoding: str = "ros2msg") -> int:
        hit = self._channels.get(topic)
        if hit is not None:
            if hit[1] != ros_type:
                raise InputError(f"topic {topic!r} already carries {hit[1]}, not {ros_type}")
            return hit[0]
        sid = self._schemas.get(ros_type)
        if sid is None:
            data = schema if schema is not None else M.schema_for(ros_type)
            sid = self._writer.register_schema(name=ros_type, encoding=encoding, data=data)
            self._schemas[ros_type] = sid
        cid = self._writer.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        self._channels[topic] = (cid, ros_type)
        self._seq[cid] = 0
        return cid

    def codec(self, ros_type: str) -> Codec:
        c = self._codecs.get(ros_type)
        if c is None:
            c = self._codecs[ros_type] = Codec(parse_schema(ros_type, M.schema_for(ros_type)))
        return c

    def write(
        self,
        topic: str,
        ros_type: str,
        data: bytes,
        log_time: float,
        publish_time: float | None = None,
        schema: bytes | None = None,
    ) -> None:
        """Write one serialized message; times are float Unix seconds."""
        lt = _ns(log_time)
        pt = _ns(publish_time) if publish_time else lt
        self._add(lambda: self._channel(topic, ros_type, schema), lt, data, pt, None)

    def _add(self, channel: Callable[[], int], log_time: int, data: bytes, publish_time: int, sequence: int | None):
        """Append one message (its channel id from ``channel()``, registered on first use) while a
        signal waits (see :meth:`__enter__`), and flush when ``flush_interval`` has passed."""
        if self._closed:
            raise InputError(f"the recorder for {self.path} is closed")
        self._busy = True
        try:
            with self._lock:
                cid = channel()
                if sequence is None:
                    sequence = self._seq[cid] = self._seq[cid] + 1
                self._writer.add_message(
                    cid, log_time=log_time, data=data, publish_time=publish_time, sequence=sequence
                )
                self.count += 1
                if time.monotonic() - self._last_flush > self._flush_interval:
                    self._writer.flush()
                    self._last_flush = time.monotonic()
        finally:
            self._busy = False
        if self._signal is not None:
            self._check_signal()

    def write_message(self, topic: str, ros_type: str, value: dict, log_time: float) -> None:
        """Encode a dict with the type's definition and write it."""
        self.write(topic, ros_type, self.codec(ros_type).encode(_plain(ros_type), value), log_time)

    # --- typed helpers ------------------------------------------------------------------------
    def write_skeleton(self, topic: str, skeleton: hf.Skeleton, log_time: float | None = None) -> None:
        """A ``hiros_skeleton_msgs/msg/StampedSkeleton`` (one marker per known joint)."""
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
        """A ``tf2_msgs/msg/TFMessage`` on ``/tf`` (or ``/tf_static``): ``(parent, child, T_parent_child)``."""
        items = [(p, c, T.translation.tolist(), T.as_quat_tuple()) for p, c, T in transforms]
        self.write(
            "/tf_static" if static else "/tf",
            M.ROS_NAMES["TFMessage"],
            M.encode_tf_message(stamp, items),
            stamp if log_time is None else log_time,
        )

    def write_alignment_step(self, topic: str, step: Any, frame_id: str, log_time: float | None = None) -> None:
        """An ``hdtfusion_msgs/msg/AlignmentStep`` with a step's diagnostics (NaN transforms when absent)."""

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
        """A ``visualization_msgs/msg/MarkerArray`` for Foxglove's and RViz's 3D views: the joints as a
        SPHERE_LIST and the bones as a LINE_LIST."""
        pos = skeleton.positions
        known = np.isfinite(pos).all(axis=1)
        row = {int(j): k for k, j in enumerate(skeleton.ids.tolist())}
        seg = [(row[a], row[b]) for a, b in bones if a in row and b in row and known[row[a]] and known[row[b]]]
        lines = pos[np.array(seg).ravel()] if seg else np.empty((0, 3))
        data = M.encode_marker_array(
            [
                (skeleton.stamp, skeleton.frame_id, ns, 0, 7, (0.05, 0.05, 0.05), color, lifetime, pos[known]),
                (skeleton.stamp, skeleton.frame_id, ns, 1, 5, (0.015, 0.0, 0.0), color, lifetime, lines),
            ]
        )
        self.write(topic, M.ROS_NAMES["MarkerArray"], data, skeleton.stamp if log_time is None else log_time)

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
        """An ``hdtfusion_msgs/msg/SignalChunk``: samples ``values`` (n,) or (n, channels) at host ``stamps``."""
        st = np.asarray(stamps, dtype=float)
        vals = np.asarray(values, dtype=float)
        channels = 1 if vals.ndim == 1 else vals.shape[1]
        first = float(st[0]) if st.size else time.time()
        sec, nsec = M.stamp_to_ros(first)
        value = {
            "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame_id},
            "sensor": sensor,
            "unit": unit,
            "sample_rate": float(sample_rate),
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
        """An ``hdtfusion_msgs/Indicators``: named values (floats, NaN allowed) at host time ``stamp``."""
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

    def copy(self, schema, channel, message) -> None:
        """Copy a message read from another recording, with its own schema and times."""

        def cid() -> int:
            hit = self._channels.get(channel.topic)
            return self._copy_channel(schema, channel) if hit is None else hit[0]

        self._add(cid, message.log_time, message.data, message.publish_time, message.sequence)

    def _copy_channel(self, schema, channel) -> int:
        name = schema.name if schema is not None else ""
        sid = self._schemas.get(name) if schema is not None else 0
        if sid is None:
            sid = self._writer.register_schema(name=schema.name, encoding=schema.encoding, data=schema.data)
            self._schemas[name] = sid
        cid = self._writer.register_channel(
            topic=channel.topic,
            message_encoding=channel.message_encoding,
            schema_id=sid,
            metadata=dict(channel.metadata),
        )
        self._channels[channel.topic] = (cid, name)
        self._seq[cid] = 0
        return cid


def _plain(ros_type: str) -> str:
    pkg, _, t = ros_type.partition("/msg/")
    return f"{pkg}/{t}" if t else ros_type


__all__ = ["Recorder"]
