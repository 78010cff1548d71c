"""Writing MCAP recordings with ROS 2 messages, crash-safe."""

from __future__ import annotations

import contextlib
import itertools
import signal
import threading
import time
from collections.abc import Iterator
from datetime import datetime, timezone
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.errors import InputError

from .._files import file_path
from . import messages as M
from .typed import MessageWriter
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


def log_ns(value: Any, name: str = "log_time") -> int:
    """Return Unix seconds as an MCAP log time (unsigned 64-bit nanoseconds); an InputError otherwise."""
    try:
        ns = round(float(value) * 1e9)
    except (TypeError, ValueError, OverflowError):  # not a number, NaN, an infinity
        raise InputError(f"Expected `{name}` in Unix seconds, got {value!r}.") from None
    if not 0 <= ns < 2**64:
        raise InputError(f"Expected `{name}` in Unix seconds from 0 to 1.8e10 (an MCAP log time), got {value!r}.")
    return ns


def _log_ns_many(values: Any) -> list[int]:
    """:func:`log_ns` of every value, checked as one array."""
    try:
        t = np.asarray(values, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError("Expected `log_times` in Unix seconds.") from None
    ns = np.round(t * 1e9)
    ok = (ns >= 0) & (ns < 2.0**64)  # log_ns's own bound; False for NaN
    if not ok.all():
        log_ns(t[~ok].flat[0], "log_times")  # the first that is not: its error
    return ns.astype(np.uint64).tolist()  # whole floats below 2^64: exactly log_ns's ints


class Recorder(MessageWriter):
    """Write an MCAP file with ROS 2 (``ros2msg`` + CDR) messages that ``ros2 bag`` and Foxglove read.

    Use as a context manager. The file stays readable if the process dies: zstd chunks are closed
    whenever they reach ``chunk_size`` bytes, written once compressed (a worker thread compresses
    them; at most 32 MiB of closed chunks wait for it), and every chunk is flushed at least every
    ``flush_interval`` seconds (wall clock), so a recording killed mid-way is readable up to its
    last complete chunk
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
        self.path = file_path(path, "recording")
        self._file = open(self.path, "wb")
        try:
            self._writer = McapWriter(self._file, chunk_size=chunk_size, compression=compression)
            self._writer.start(profile="ros2", library=library)
        except BaseException:
            self._file.close()  # no handle left open when the writer cannot be built
            raise
        super().__init__()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq: dict[int, int] = {}
        self._flush_interval = float(flush_interval)
        self._last_flush = time.monotonic()
        self._closed = False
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
        """Start recording: the flush timer and the signal handlers.

        Start the flush timer, and (in the main thread) turn SIGTERM, SIGHUP and a default Ctrl-C
        into a KeyboardInterrupt raised only between writes, never inside one.
        """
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
        """Close the recording, saying whether it ended complete, stopped or failed."""
        if exc_type is None:
            ended = "complete"
        elif issubclass(exc_type, KeyboardInterrupt):
            ended = "interrupted"
        else:
            ended = f"failed: {exc_type.__name__}: {exc}"
        self.close(ended=ended)

    def close(self, ended: str = "complete", *, started_at: str | None = None, ended_at: str | None = None) -> None:
        """Write how the recording ended and the summary, and close the file.

        Write how the recording ended (see the class), the summary, and close the file
        (idempotent: only the first call writes). Restores the signal handlers ``with`` replaced.
        ``started_at`` (ISO 8601, UTC) replaces the time the recorder was opened: a copy says when
        its source started.

        Parameters
        ----------
        ended : str
            How the recording ended.
        started_at : str, optional
            When it started (ISO 8601), by default when the recorder was made.
        ended_at : str, optional
            When it ended (ISO 8601), by default now: a copy says when its source ended.
        """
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
                                "ended_at": ended_at or _utc_now(),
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

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """Write a Metadata record now (a name and string pairs; for example who the streams belong to).

        Parameters
        ----------
        name : str
            The record's name (``hdtfusion.recording`` is the recorder's own, written at close).
        metadata : dict of str to str
            Its pairs.
        """
        if name == RECORDING_METADATA:
            raise ValueError(f"{RECORDING_METADATA} is written by the recorder itself when it closes")
        bad = [k for k, v in metadata.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise TypeError(f"metadata pairs must be strings, got {bad[0]!r}: {metadata[bad[0]]!r}")
        self._busy = True
        try:
            with self._lock:
                self._writer.add_metadata(name, dict(metadata))
        finally:
            self._busy = False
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
        cid = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=sid, metadata=self.topic_metadata.get(topic)
        )
        self._channels[topic] = (cid, ros_type)
        self._seq[cid] = 0
        return cid

    def write(
        self,
        topic: str,
        ros_type: str,
        data: bytes,
        log_time: float,
        publish_time: float | None = None,
        schema: bytes | None = None,
    ) -> None:
        """Write one serialized message; times are float Unix seconds.

        Parameters
        ----------
        topic : str
            The topic.
        ros_type : str
            Its message type.
        data : bytes
            The serialized message (CDR).
        log_time : float
            Unix seconds.
        publish_time : float, optional
            Unix seconds (the log time by default).
        schema : bytes, optional
            The type's definition, when it is not one of hdtfusion's.
        """
        if not (isinstance(topic, str) and topic) or not (isinstance(ros_type, str) and ros_type):
            raise InputError(f"Expected a topic and a message type (non-empty strings), got {topic!r}, {ros_type!r}.")
        if not isinstance(data, (bytes, bytearray, memoryview)) or not (
            schema is None or isinstance(schema, (bytes, bytearray))
        ):
            raise InputError(f"Expected the message (and a schema) as bytes, got {type(data).__name__}.")
        lt = log_ns(log_time)
        pt = log_ns(publish_time, "publish_time") if publish_time else lt
        with self._appending():
            cid = self._channel(topic, ros_type, schema)
            seq = self._seq[cid] = self._seq[cid] + 1
            self._writer.add_message(cid, log_time=lt, data=data, publish_time=pt, sequence=seq)
            self.count += 1

    #: Messages :meth:`write_many` appends under one hold of the lock (a signal waits that long).
    MANY = 512

    def write_many(self, topic: str, ros_type: str, datas: list[bytes], log_times: list[float]) -> None:
        """Write several messages of one topic, the lock taken once per block.

        :meth:`write` of each message (the same records), the channel looked up once and the
        lock taken once per :attr:`MANY` messages.

        Parameters
        ----------
        topic : str
            The topic.
        ros_type : str
            Its message type.
        datas : list of bytes
            The serialized messages.
        log_times : list of float
            Their log times, Unix seconds.
        """
        add = self._writer.add_messages
        for k in range(0, len(datas), self.MANY):
            block = datas[k : k + self.MANY]
            lts = _log_ns_many(log_times[k : k + self.MANY])
            with self._appending():
                cid = self._channel(topic, ros_type)
                seq = self._seq[cid]
                add(itertools.repeat(cid), lts, block, lts, range(seq + 1, seq + 1 + len(block)))
                self.count += len(block)
                self._seq[cid] = seq + len(block)

    @contextlib.contextmanager
    def _appending(self) -> Iterator[None]:
        """Hold the lock while messages are appended, a signal waiting for the end (see :meth:`__enter__`).

        Then flush when ``flush_interval`` has passed, and act on the signal.
        """
        if self._closed:
            raise InputError(f"the recorder for {self.path} is closed")
        self._busy = True
        try:
            with self._lock:
                yield
                if time.monotonic() - self._last_flush > self._flush_interval:
                    self._writer.flush()
                    self._last_flush = time.monotonic()
        finally:
            self._busy = False
        if self._signal is not None:
            self._check_signal()

    def copy(self, schema, channel, message) -> None:
        """Copy a message read from another recording, with its own schema and times.

        Parameters
        ----------
        schema : Schema or None
            The message's schema.
        channel : Channel
            Its channel.
        message : Message
            The message.
        """
        self.copy_many([(schema, channel, message)])

    def copy_many(self, items: list) -> None:
        """Copy messages read from another recording, the lock taken once per :attr:`MANY`.

        :meth:`copy` of each ``(schema, channel, message)`` in turn (the same records).

        Parameters
        ----------
        items : list of (Schema or None, Channel, Message)
            As :func:`~hdtfusion.adapters.mcap_io.iter_raw` yields them.
        """
        channels = self._channels
        for k in range(0, len(items), self.MANY):
            block = items[k : k + self.MANY]
            with self._appending():
                cids = []
                for schema, channel, _ in block:
                    hit = channels.get(channel.topic)
                    cids.append(self._copy_channel(schema, channel) if hit is None else hit[0])
                msgs = [m for _, _, m in block]
                self._writer.add_messages(
                    cids,
                    [m.log_time for m in msgs],
                    [m.data for m in msgs],
                    [m.publish_time for m in msgs],
                    [m.sequence for m in msgs],
                )
                self.count += len(block)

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


__all__ = ["Recorder"]
