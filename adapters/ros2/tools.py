"""What a ROS user reaches for, without ROS.

List the graph's topics, echo one, play a recording onto the graph, record topics to MCAP
(``hdtfusion ros2 topics | echo | play | record``).
"""

from __future__ import annotations

import heapq
import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from hdtfusion.adapters.mcap_io import messages as M
from hdtfusion.adapters.mcap_io.reader import iter_raw, topics
from hdtfusion.adapters.mcap_io.recorder import Recorder
from hdtfusion.adapters.mcap_io.ros2msg import normalize, parse_schema

from hdtfusion.errors import ConfigError, HdtfusionError, InputError
from hdtfusion.outputs import SafeOutput, ended_normally

from .graph import Graph, idl_type
from .live import codec_for, shared_graph
from .names import QosProfile, qos_for

log = logging.getLogger(__name__)


def discover(graph: Graph, wait_s: float = 2.0) -> list[tuple[str, str, int, int]]:
    """Return every ROS 2 topic seen on the graph within ``wait_s``.

    ``(topic, type, publishers, subscribers)`` of every ROS 2 topic seen on the graph within
    ``wait_s`` seconds (DDS built-in discovery), sorted by topic.

    Parameters
    ----------
    graph : Graph
        The participant.
    wait_s : float
        Seconds to listen.

    Returns
    -------
    list of (str, str, int, int)
        As above.
    """
    time.sleep(wait_s)
    table: dict[tuple[str, str], list[int]] = {}
    for ep in graph.endpoints():
        row = table.setdefault((ep.topic, ep.type), [0, 0])
        row[0 if ep.kind == "publisher" else 1] += 1
    return [(t, ty, p, s) for (t, ty), (p, s) in sorted(table.items())]


def topic_type(graph: Graph, topic: str, wait_s: float = 5.0) -> str:
    """Return the type of ``topic`` as its publishers announce it, waiting up to ``wait_s`` seconds.

    Parameters
    ----------
    graph : Graph
        The participant.
    topic : str
        The topic.
    wait_s : float
        Seconds to wait.

    Returns
    -------
    str
        The type.
    """
    deadline = time.monotonic() + wait_s
    while True:
        types = {ep.type for ep in graph.endpoints() if ep.topic == topic and ep.kind == "publisher"}
        if types:
            if len(types) > 1:
                raise InputError(f"{topic} is published with several types: {sorted(types)}; pass --type")
            return types.pop()
        if time.monotonic() > deadline:
            raise InputError(f"no publisher of {topic} seen within {wait_s:g} s; pass --type to subscribe anyway")
        time.sleep(0.1)


def summary_line(ros_type: str, data: bytes, *, full: bool = False) -> str:
    """Return what a message holds, for ``echo``: one line, or with ``full`` every field whole.

    The line gives the stamp, the frame and each field, long arrays and lists by their size and
    ends; ``full`` gives one ``field: value`` line per field, every value whole, as
    ``ros2 topic echo`` does (an ``Indicators`` message as ``name: value`` lines).

    Parameters
    ----------
    ros_type : str
        The message type.
    data : bytes
        The message.
    full : bool
        Every field whole, a line each.

    Returns
    -------
    str
        The text.
    """
    value = codec_for(ros_type).decode(ros_type.replace("/msg/", "/"), data)
    if not full:
        return _short(value)
    if {"names", "values"} <= set(value) and len(value["names"]) == len(value["values"]):  # Indicators
        head = {k: v for k, v in value.items() if k not in ("names", "values")}
        pairs = [f"{n}: {v:.9g}" for n, v in zip(value["names"], np.asarray(value["values"]).tolist())]
        return "\n".join([*_lines(head), *pairs, "---"])
    return "\n".join([*_lines(value), "---"])


def _lines(value, indent: str = "") -> list[str]:
    """Return ``value`` as YAML-like ``field: value`` lines, everything whole."""
    out = []
    for k, v in value.items():
        if isinstance(v, dict) and set(v) != {"sec", "nanosec"}:
            out += [f"{indent}{k}:", *_lines(v, indent + "  ")]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            out.append(f"{indent}{k}:")
            for item in v:
                inner = _lines(item, indent + "  ")
                out += [f"{indent}- {inner[0].lstrip()}", *inner[1:]] if inner else [f"{indent}- {{}}"]
        else:
            whole = np.asarray(v).tolist() if isinstance(v, np.ndarray) else v
            out.append(f"{indent}{k}: {_short(whole) if isinstance(whole, dict) else whole!r}")
    return out


def _short(value, depth: int = 0) -> str:
    if isinstance(value, dict):
        if set(value) == {"sec", "nanosec"}:
            return f"{value['sec'] + value['nanosec'] * 1e-9:.9f}"
        parts = [f"{k}={_short(v, depth + 1)}" for k, v in value.items()]
        return "{" + ", ".join(parts) + "}"
    if isinstance(value, np.ndarray):
        if value.size <= 6:
            return "[" + ", ".join(f"{x:.6g}" for x in value.tolist()) + "]"
        return f"[{value.size} values: {value.flat[0]:.6g} ... {value.flat[-1]:.6g}]"
    if isinstance(value, list):
        if len(value) > 3 and depth > 0:
            if all(v == value[0] for v in value[1:]):  # (16 different names were shown as "16 x first")
                return f"[{len(value)} x {_short(value[0], depth + 1)}]"
            return "[" + ", ".join(_short(v, depth + 1) for v in value[:3]) + f", ... ({len(value)} items)]"
        return "[" + ", ".join(_short(v, depth + 1) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.6g}"
    return repr(value) if isinstance(value, str) else str(value)


def echo(
    graph: Graph,
    topic: str,
    ros_type: str,
    emit: Callable[[str], None],
    *,
    count: int | None = None,
    timeout_s: float | None = None,
    qos: QosProfile | None = None,
    full: bool = False,
) -> int:
    """Print one line per message of ``topic`` until ``count`` messages or ``timeout_s`` seconds.

    Returns the number printed. A message that does not decode is shown with its first bytes.

    Parameters
    ----------
    graph : Graph
        The participant.
    topic : str
        The topic.
    ros_type : str
        Its message type.
    emit : callable
        Takes each line.
    count : int, optional
        Messages to print.
    timeout_s : float, optional
        Seconds to wait at most.
    qos : QosProfile, optional
        The reader's QoS (the topic's default).
    full : bool
        Each message whole (:func:`summary_line`).

    Returns
    -------
    int
        As above.
    """
    done = threading.Event()
    seen = 0
    lock = threading.Lock()

    def on_data(data: bytes, stamp_ns: int) -> None:
        nonlocal seen
        with lock:
            if done.is_set():
                return
            try:
                line = summary_line(ros_type, data, full=full)
            except HdtfusionError as exc:
                line = f"(not a {ros_type}: {exc}; first bytes {data[:32].hex()})"
            emit(line)
            seen += 1
            if count is not None and seen >= count:
                done.set()

    reader = graph.reader(topic, ros_type, qos or qos_for(topic), on_data)
    try:
        done.wait(timeout_s)
    finally:
        done.set()
        reader.close()
    return seen


def _types_of(path) -> dict[str, tuple[str, dict]]:
    """``topic -> (pkg/msg/Type, definitions)`` of a recording's CDR topics, from its schemas."""
    out: dict[str, tuple[str, dict]] = {}
    seen: set[str] = set()
    total = len({i.topic for i in topics(path, time_ranges=False)})
    for schema, channel, _ in iter_raw(path, warn=False):  # until every topic's first message
        if channel.topic in seen:
            continue
        seen.add(channel.topic)
        if schema is not None and channel.message_encoding == "cdr":
            out[channel.topic] = (normalize(schema.name).replace("/", "/msg/"), parse_schema(schema.name, schema.data))
        if len(seen) == total:
            break
    return out


#: Seconds ``play`` waits once its writers have found their subscribers, before the first message.
#: Discovery is two announcements crossing: the writer sees a reader before that reader has seen the
#: writer, and a volatile reader drops what comes from a writer it does not know yet (under load,
#: the first message). The second announcement follows the first within milliseconds when idle.
SETTLE_S = 1.0


def play(
    path,
    graph: Graph,
    *,
    rate: float = 1.0,
    loop: bool = False,
    topics_: list[str] | None = None,
    stop: threading.Event | None = None,
    on_message: Callable[[str, float], None] | None = None,
    wait_s: float = 2.0,
) -> int:
    """Publish a recording's messages on the graph at their recorded pace.

    Publish a recording's messages on the graph at their recorded pace (``rate`` x), each topic
    with its type and the bytes as recorded; ``/tf_static`` latched. Returns the messages sent.
    The first message waits until every topic has a subscriber, or ``wait_s`` seconds, then
    :data:`SETTLE_S` more, so that the subscribers know the writers in turn.

    The messages of all topics go out in log-time order; their header stamps are the recording's
    (as ``ros2 bag play`` does), so a session fed by it aligns exactly what ``hdtfusion align`` does.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    graph : Graph
        The participant.
    rate : float
        Times the recorded pace.
    loop : bool
        Start again at the end.
    topics_ : list of str, optional
        The topics to play (every CDR topic by default).
    stop : threading.Event, optional
        Set to stop.
    on_message : callable, optional
        ``on_message(topic, stamp)`` after each message.
    wait_s : float
        Seconds to wait for subscribers before the first message.

    Returns
    -------
    int
        As above.
    """
    if not rate > 0 or not math.isfinite(rate):
        raise InputError(f"Expected a positive --rate, got {rate!r}.")
    writers = _play_writers(path, graph, topics_)
    deadline = time.monotonic() + wait_s  # let discovery match the session's readers first
    matched = [w.wait_matched(max(deadline - time.monotonic(), 0.0)) for w in writers.values()]
    if any(matched):
        time.sleep(SETTLE_S)
    sent = 0
    stop = stop or threading.Event()
    while not stop.is_set():
        sent += _play_once(path, writers, rate, stop, on_message)
        if not loop:
            break
    for w in writers.values():  # the last messages reach their subscribers before we go
        w.flush(2.0)
    return sent


def _play_writers(path, graph: Graph, topics_: list[str] | None) -> dict:
    """Return a writer per topic played, with the recorded type; a topic whose type DDS refuses is left out."""
    types = _types_of(path)
    wanted = sorted(types) if topics_ is None else topics_
    missing = [t for t in wanted if t not in types]
    if missing:
        raise InputError(f"{path} has no CDR topic {missing[0]!r}; it has {sorted(types)}")
    writers = {}
    for t in wanted:
        ros_type, defs = types[t]
        try:
            writers[t] = graph.writer(t, ros_type, qos_for(t), definitions=defs)
        except ConfigError as exc:
            log.warning("%s: not played (%s)", t, exc)
    return writers


def _play_once(path, writers: dict, rate: float, stop: threading.Event, on_message) -> int:
    """One pass over the recording at ``rate`` x its pace; returns the messages sent."""
    sent = 0
    wall0 = t0 = math.nan
    for log_ns, topic, data in _merged(path, list(writers)):
        if stop.is_set():
            break
        stamp = log_ns * 1e-9
        if math.isnan(t0):
            t0, wall0 = stamp, time.monotonic()
        due = (stamp - t0) / rate - (time.monotonic() - wall0)
        if due > 0:
            stop.wait(due)
        writers[topic].write(data)
        sent += 1
        if on_message is not None:
            on_message(topic, stamp)
    return sent


def _merged(path, wanted: list[str]) -> Iterator[tuple[int, str, bytes]]:
    """Return the messages of ``wanted`` topics in log-time order: one lazy reader per topic, merged."""

    def one(topic: str):
        for _, channel, message in iter_raw(path, [topic]):
            yield message.log_time, channel.topic, bytes(message.data)

    return heapq.merge(*(one(t) for t in wanted), key=lambda m: m[0])


def record(
    graph: Graph,
    out,
    wanted: list[tuple[str, str]],
    *,
    duration_s: float | None = None,
    stop: threading.Event | None = None,
    force: bool = False,
    on_first: Callable[[str], None] | None = None,
) -> int:
    """Record ROS 2 topics to an MCAP file.

    Record ``(topic, type)`` pairs to an MCAP file through the crash-consistent recorder (a file
    interrupted by Ctrl-C or a crash stays readable); returns the messages recorded.
    ``on_first(topic)`` is called (from the DDS receive thread) once a topic's first message is
    recorded.

    The recording is written under ``<stem>.partial.mcap`` and renamed to ``out`` when it is
    complete, so an existing ``out`` (replaced with ``force``) is intact until then. Without
    ``duration_s`` a recording ends with ``stop``, Ctrl-C, SIGTERM or SIGHUP and is complete. With
    it, a signal before the end is an interruption: the partial file is kept under its name and
    :class:`RecordInterrupted` (a :class:`KeyboardInterrupt`) says where.

    Parameters
    ----------
    graph : Graph
        The participant.
    out : str or os.PathLike
        The MCAP file.
    wanted : list of (str, str)
        ``(topic, type)`` pairs.
    duration_s : float, optional
        Seconds to record (until ``stop`` or Ctrl-C by default).
    stop : threading.Event, optional
        Set to stop.
    force : bool
        Replace an existing file (once the new one is complete).
    on_first : callable, optional
        As above.

    Returns
    -------
    int
        As above.
    """
    for _, ros_type in wanted:
        idl_type(ros_type)  # a type hdtfusion has no definition of is refused before any file exists
    target = SafeOutput(out, force=force)
    stop = stop or threading.Event()
    ended = "complete"
    try:
        with Recorder(target.partial) as rec:
            ended = _record_until(graph, rec, wanted, duration_s, stop, on_first)
            rec.close(ended=ended)
    finally:
        kept = target.finish(ended_normally(ended))
    if not ended_normally(ended):
        raise RecordInterrupted(ended, kept)
    return rec.count


class RecordInterrupted(KeyboardInterrupt):
    """A recording with a set duration was stopped before its end.

    Attributes
    ----------
    ended : str
        How it ended (``"interrupted by SIGTERM"``).
    kept : Path or None
        The partial file that holds what was recorded.
    """

    def __init__(self, ended: str, kept: Path | None) -> None:
        super().__init__(ended)
        self.ended = ended
        self.kept = kept


def _record_until(graph: Graph, rec: Recorder, wanted, duration_s, stop, on_first) -> str:
    """Record until the duration ends or the recording is stopped; how it ended."""
    readers = []

    def writer_for(topic: str, ros_type: str):
        schema = M.schema_for(ros_type)
        first = [True]

        def on_data(data: bytes, stamp_ns: int) -> None:
            rec.write(topic, ros_type, data, time.time(), publish_time=stamp_ns * 1e-9 or None, schema=schema)
            if first[0] and on_first is not None:
                first[0] = False
                on_first(topic)

        return on_data

    received: list[int] = []
    previous = _stop_on_signals(stop, received)
    try:
        for topic, ros_type in wanted:
            readers.append(graph.reader(topic, ros_type, qos_for(topic), writer_for(topic, ros_type)))
        stopped = stop.wait(duration_s)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for r in readers:
            r.close()
    if received:
        how = "the user" if received[0] == signal.SIGINT else signal.Signals(received[0]).name
        return f"stopped by {how}" if duration_s is None else f"interrupted by {how}"
    return "stopped" if stopped else "complete"


def _stop_on_signals(stop: threading.Event, received: list[int]) -> dict:
    """Turn Ctrl-C, SIGTERM and SIGHUP into ``stop`` (noted in ``received``); the handlers replaced.

    The recorder's own handlers raise KeyboardInterrupt between writes, but the writes come from the
    DDS receive thread: a signal during one was raised there, and the recording ran on to its end.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def on_signal(signum: int, frame: object) -> None:
        received.append(signum)
        stop.set()

    wanted = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    return {sig: signal.signal(sig, on_signal) for sig in wanted}


__all__ = [
    "SETTLE_S",
    "RecordInterrupted",
    "discover",
    "echo",
    "play",
    "record",
    "shared_graph",
    "summary_line",
    "topic_type",
]
