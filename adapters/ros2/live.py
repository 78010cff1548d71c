"""``hdtfusion live`` on a ROS 2 graph: the ``ros2`` source and sink, sharing one participant.

The sink publishes what an MCAP recording of the session holds (through the same encoders), the
source reads the trackers' and sensors' topics; both use the session's ``session.ros2`` domain and
scope, so one process is one participant on the graph.
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
import time
from collections import deque

import numpy as np
from hdtfusion.adapters.mcap_io import messages as M
from hdtfusion.adapters.mcap_io.live import MessageSink
from hdtfusion.adapters.mcap_io.reader import signal_from, skeletons_from
from hdtfusion.adapters.mcap_io.typed import MessageWriter, codec_for

import hdtfusion as hf
from hdtfusion import streams as S
from hdtfusion.errors import ConfigError, HdtfusionError, ProtocolError
from hdtfusion.streams import Item

from .graph import SCOPES, Graph, Writer, check_domain_id
from .names import dds_topic, qos_for

log = logging.getLogger(__name__)

#: What a ``ros2`` sink can publish (``session.ros2.publish``), and its default.
PUBLISH = ("tf", "aligned_skeleton", "indicators", "diagnostics", "alignment", "inputs")
DEFAULT_PUBLISH = ("tf", "aligned_skeleton", "indicators", "diagnostics")
#: The message types a ``ros2`` source reads.
SOURCE_TYPES = (
    "hiros_skeleton_msgs/msg/StampedSkeleton",
    "visualization_msgs/msg/MarkerArray",
    "hdtfusion_msgs/msg/SignalChunk",
)

_GRAPHS: dict[int, Graph] = {}
_GRAPH_LOCK = threading.Lock()


def shared_graph(domain_id: int = 0, scope: str = "machine") -> Graph:
    """Return the process's participant on a ROS domain.

    Made on first use, then shared by every source and sink of the session (one participant per domain
    and process).

    Parameters
    ----------
    domain_id : int
        The ROS domain.
    scope : str
        ``machine`` or ``network``.

    Returns
    -------
    Graph
        The participant.
    """
    with _GRAPH_LOCK:
        hit = _GRAPHS.get(domain_id)
        if hit is None:
            hit = _GRAPHS[domain_id] = Graph(domain_id, scope)
            log.info("ROS 2 domain %d, %s scope: %s", domain_id, scope, hit.configuration)
        elif hit.scope != scope:
            raise ConfigError(
                f"domain {domain_id} is already joined with scope {hit.scope!r} in this process, not {scope!r}",
                key="scope",
            )
        return hit


def exposure_notice(graph: Graph) -> str:
    """Return the line a session prints at start about its DDS exposure.

    What a session prints at start.

    Which configuration the participant uses and who can reach it: the ``network`` scope, or, under
    ``machine``, the UDP ports Cyclone DDS binds on every interface whatever its configuration.

    Parameters
    ----------
    graph : Graph
        The participant.

    Returns
    -------
    str
        The line.
    """
    if graph.scope == "network":
        return (
            f"ROS 2: domain {graph.domain_id} on this host's network interfaces ({graph.configuration}); "
            "any host of the network can join the graph"
        )
    ports = graph.wildcard_ports()
    if not ports:
        return f"ROS 2: domain {graph.domain_id}, {graph.configuration}"
    return (
        f"ROS 2: {graph.configuration}, but Cyclone DDS binds UDP port(s) {', '.join(map(str, ports))} on every "
        "interface (0.0.0.0); a host of the network can send to them (see docs/ros2.md to block it)"
    )


class Publisher(MessageWriter):
    """hdtfusion's messages on a ROS 2 graph.

    One DDS writer per topic, made on first use with :func:`~.names.qos_for`, each message stamped with
    its time.
    """

    def __init__(self, graph: Graph) -> None:
        super().__init__()
        self.graph = graph
        self._writers: dict[str, Writer] = {}
        self.count = 0

    def writer(self, topic: str, ros_type: str) -> Writer:
        """Return the topic's writer, made with its QoS on first use.

        Parameters
        ----------
        topic : str
            The topic.
        ros_type : str
            Its message type.

        Returns
        -------
        Writer
            The writer.
        """
        w = self._writers.get(topic)
        if w is None:
            dds_topic(topic)  # a bad name is refused before anything is made
            w = self._writers[topic] = self.graph.writer(topic, ros_type, qos_for(topic))
        return w

    def write(self, topic: str, ros_type: str, data: bytes, log_time: float) -> None:
        """Publish one serialized message on a topic.

        Parameters
        ----------
        topic : str
            The topic.
        ros_type : str
            Its message type.
        data : bytes
            The serialized message.
        log_time : float
            Its stamp, Unix seconds (the DDS source timestamp).
        """
        self.writer(topic, ros_type).write(data, round(log_time * 1e9))
        self.count += 1

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait for the subscribers to acknowledge what every writer sent, ``timeout_s`` in all.

        Parameters
        ----------
        timeout_s : float
            Seconds to wait in all.

        Returns
        -------
        bool
            True when every subscriber acknowledged.
        """
        deadline = time.monotonic() + timeout_s
        return all(w.flush(max(deadline - time.monotonic(), 0.0)) for w in list(self._writers.values()))


class Ros2Sink(MessageSink):
    """Publishes a live session on a ROS 2 graph (``session.ros2``; extra ``ros2``).

    Parameters
    ----------
    domain_id : int
        The ROS domain, default 0.
    scope : {"machine", "network"}
        ``machine`` (default) keeps it on this host.
    publish : list of str
        Any of ``tf`` (``/tf``, the estimate per step, and ``/tf_static``), ``aligned_skeleton``,
        ``indicators`` (``/hdtfusion/ergonomics|hrv|eda|workcell`` and alerts), ``diagnostics``
        (``/diagnostics``: the alignment's health and the streams' rates, once a second),
        ``alignment`` (every step's ``AlignmentStep``) and ``inputs`` (the sources' items,
        re-published on ``/<source>/<stream>``). Default: the first four.
    static_transforms : list of mappings
        ``{parent, child, translation: [x, y, z], rotation: [x, y, z, w]}``, published once on
        ``/tf_static`` (transient local: late joiners get them too).
    """

    def __init__(
        self,
        domain_id: int = 0,
        scope: str = "machine",
        publish=DEFAULT_PUBLISH,
        static_transforms=(),
    ) -> None:
        self.graph = shared_graph(domain_id, scope)
        pub = Publisher(self.graph)
        cats = {"tf", "aligned_skeleton", "indicators", "alignment", "inputs"} & set(publish)
        super().__init__(pub, cats)
        self.publisher = pub
        self.diagnostics = "diagnostics" in publish
        self._rates: dict[str, deque] = {}
        self._counts: dict[str, int] = {}
        self._last_step = None
        self._steps = 0
        self._next_diag = 0.0
        self.notice = exposure_notice(self.graph)
        self.graph.announced = True
        for topic, ros_type in _topics_of(set(publish)):  # discovered at start, not at the first message
            pub.writer(topic, ros_type)
        static = _static_list(list(static_transforms), "static_transforms")
        if static and "tf" in publish:
            items = [(s["parent"], s["child"], s["transform"]) for s in static]
            pub.write_transforms(items, time.time(), static=True)

    @staticmethod
    def check_options(options: dict, key: str) -> dict:
        """Check the ``session.ros2`` options.

        Parameters
        ----------
        options : dict
            The ``session.ros2`` options.
        key : str
            Their key path, named by an error.

        Returns
        -------
        dict
            The options checked.
        """
        spec = {
            "domain_id": check_domain_id,
            "scope": S.one_of(*SCOPES),
            "publish": _publish_list,
            "static_transforms": lambda v, k: (_static_list(v, k), v)[1],  # converted when the sink starts
        }
        return S.check_options(options, spec, key)

    def write_item(self, source: str, item: Item) -> None:
        """Publish one item, and count it for the diagnostics.

        Parameters
        ----------
        source : str
            The source's name.
        item : Item
            The item.
        """
        super().write_item(source, item)
        key = f"{source}/{item.stream}"
        self._counts[key] = self._counts.get(key, 0) + 1
        self._rates.setdefault(key, deque(maxlen=64)).append(time.monotonic())
        self._diagnose(item.stamp)

    def write_step(self, step, frame_id: str) -> None:
        """Publish an alignment step, and keep it for the diagnostics.

        Parameters
        ----------
        step : AlignmentStep
            The step.
        frame_id : str
            The markerless skeleton's frame.
        """
        super().write_step(step, frame_id)
        self._last_step, self._steps = step, self._steps + 1
        self._diagnose(step.stamp)

    def _diagnose(self, stamp: float) -> None:
        now = time.monotonic()
        if not self.diagnostics or now < self._next_diag:
            return
        self._next_diag = now + 1.0
        self.publisher.write_diagnostics("/diagnostics", stamp, self.statuses())

    def statuses(self) -> list[tuple[int, str, str, dict]]:
        """Return the ``/diagnostics`` entries now.

        The alignment (OK aligned, WARN skipped or none yet) and each stream's rate over its last 64 items.

        Returns
        -------
        list of (int, str, str, dict)
            Each status's level, name, message and values.
        """
        st = self._last_step
        out: list[tuple[int, str, str, dict]]
        if st is None:
            out = [(1, "hdtfusion: alignment", "no alignment step yet", {"steps": 0})]
        else:
            ok = st.transform is not None and st.skipped is None
            values: dict[str, object] = {
                "steps": self._steps,
                "rms_m": f"{st.rms:.4f}",
                "clusters": st.n_clusters,
                "rotation_pairs": st.n_rotation_pairs,
                "skipped": st.skipped or "",
            }
            out = [(0 if ok else 1, "hdtfusion: alignment", "aligned" if ok else f"skipped: {st.skipped}", values)]
        for key, arrivals in sorted(self._rates.items()):
            rate = S.arrival_rate(arrivals)
            stale = time.monotonic() - arrivals[-1] > 5.0
            out.append(
                (3 if stale else 0, f"hdtfusion: {key}", "stale" if stale else f"{rate:.1f} Hz",
                 {"rate_hz": f"{rate:.2f}", "count": self._counts[key]})
            )  # fmt: skip
        return out

    def close(self, ended: str = "complete") -> None:
        """Publish the last diagnostics, wait for the subscribers, and close.

        Publish the last diagnostics and wait (up to 2 s in all) for the subscribers to
        acknowledge what was sent, the end-of-session steps included.

        Parameters
        ----------
        ended : str
            How the session ended (unused).
        """
        if self.diagnostics:
            self._next_diag = 0.0
            self._diagnose(time.time())
        self.publisher.flush(2.0)


#: The topics each category publishes, made when the sink starts.
_TOPICS = {
    "tf": [("/tf", "TFMessage"), ("/tf_static", "TFMessage")],
    "aligned_skeleton": [("/hdtfusion/aligned_skeleton", "StampedSkeleton")],
    "indicators": [(f"/hdtfusion/{s}", "Indicators") for s in ("ergonomics", "hrv", "eda", "workcell", "alerts")],
    "diagnostics": [("/diagnostics", "DiagnosticArray")],
    "alignment": [("/hdtfusion/alignment", "AlignmentStep")],
}


def _topics_of(categories: set[str]) -> list[tuple[str, str]]:
    return [(t, M.ROS_NAMES[ty]) for c in sorted(categories) for t, ty in _TOPICS.get(c, [])]


def _publish_list(value, key: str) -> list[str]:
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(f"expected a list of {list(PUBLISH)}", key=key)
    for k, v in enumerate(value):
        if v not in PUBLISH:
            raise ConfigError(f"expected one of {list(PUBLISH)}, got {v!r}", key=f"{key}[{k}]")
    return list(value)


def _static_list(value, key: str) -> list[dict]:
    from hdtfusion.frames import read_static_transforms

    return [{"parent": p, "child": c, "transform": t} for p, c, t in read_static_transforms(value, key)]


# --- the source -----------------------------------------------------------------------------------
def nearest_body(skeletons: list[hf.Skeleton]) -> hf.Skeleton:
    """Return the body whose joints' centroid is nearest to the camera (the frame's origin).

    Parameters
    ----------
    skeletons : list of Skeleton
        The bodies of one message.

    Returns
    -------
    Skeleton
        The nearest.
    """

    def distance(s: hf.Skeleton) -> float:
        p = s.positions[np.isfinite(s.positions).all(axis=1)]
        return float(np.linalg.norm(p.mean(axis=0))) if len(p) else math.inf

    return min(skeletons, key=distance)


def decode_items(ros_type: str, data: bytes, options: dict) -> list[Item]:
    """Return the items of one message of a ``ros2`` source.

    A skeleton item for every body of a skeleton message (the aligner takes the suit's operator
    among the bodies of one stamp: docs/operators.md), or a signal chunk. Raises
    :class:`~hdtfusion.ProtocolError` for bytes that are not the type.

    Parameters
    ----------
    ros_type : str
        The message type.
    data : bytes
        The message.
    options : dict
        The source's options.

    Returns
    -------
    list of Item
        The items (none when the message holds no body).
    """
    plain = ros_type.replace("/msg/", "/")
    codec = codec_for(ros_type)
    if plain == "hdtfusion_msgs/SignalChunk":
        fields = signal_from(plain, codec, data)
        stamp = float(fields["stamps"][-1]) if fields["stamps"].size else time.time()
        return [Item(options["stream"], "signal", _stamp(stamp, plain, data), fields)]
    bodies = skeletons_from(plain, codec, data, options.get("frame_id", ""), system=options.get("system"))
    body = options.get("body", "all")
    if body == "nearest" and len(bodies) > 1:
        bodies = [nearest_body(bodies)]
    elif body not in ("all", "nearest"):
        bodies = [s for s in bodies if s.skeleton_id == body]
    return [Item(options["stream"], "skeleton", _stamp(s.stamp, plain, data), s, options["role"]) for s in bodies]


def _stamp(stamp: float, type_name: str, data: bytes) -> float:
    """Return a received stamp that hdtfusion can publish and record again; a ProtocolError otherwise.

    A negative stamp failed at the next DDS write (return code -3), and ``sec = 2^31 - 1,
    nanosec = 999999999`` rounds to 2^31 s, past a ROS time, when encoded again.
    """
    try:
        M.stamp_to_ros(stamp)
    except HdtfusionError:
        raise ProtocolError(f"{type_name}: the stamp {stamp!r} s is no ROS time hdtfusion can send on", data) from None
    if stamp < 0:
        raise ProtocolError(f"{type_name}: the stamp {stamp!r} s lies before 1970", data)
    return stamp


async def ros2_source(options: dict):
    """Yield a live-session source: one ROS 2 topic.

    Options: ``topic``; ``type`` (``hiros_skeleton_msgs/msg/StampedSkeleton``,
    ``visualization_msgs/msg/MarkerArray`` in the Azure Kinect driver's body-tracking layout, or
    ``hdtfusion_msgs/msg/SignalChunk``); ``system`` (``kinect`` or ``xsens``; default by type) and
    ``role`` (``reference`` for kinect, ``moving`` for xsens) for skeletons; ``body`` (``all``, the
    default: every body of a message, among which the aligner finds the suit's operator; a body
    id; or ``nearest``: the body nearest to the camera); ``stream`` (the item stream,
    default ``markerless``/``inertial`` for skeletons, the topic's last part for signals);
    ``reliability`` (``reliable``, the default, or ``best_effort``); ``domain_id`` and ``scope``
    (the session's ``session.ros2``). Stamps are the messages' header stamps (ROS time: Unix
    seconds); a message that cannot be decoded is logged with its first bytes, and the stream goes on.

    Parameters
    ----------
    options : dict
        The source's options (above) and its ``name``.
    """
    opts = _source_defaults(options)
    graph = shared_graph(opts.get("domain_id", 0), opts.get("scope", "machine"))
    inbox = Inbox(asyncio.get_running_loop())
    reader = graph.reader(
        opts["topic"], opts["type"], qos_for(opts["topic"], opts.get("reliability")), lambda data, _ns: inbox.put(data)
    )
    log.info("ros2 source %s: %s (%s)", opts["topic"], opts["type"], graph.configuration)
    if not graph.announced:  # no ros2 sink printed it
        graph.announced = True
        exposed = graph.scope == "network" or bool(graph.wildcard_ports())
        log.log(logging.WARNING if exposed else logging.INFO, exposure_notice(graph))
    skipped = 0
    try:
        while True:
            for k, data in enumerate(await inbox.take()):
                if k % 64 == 63:
                    await asyncio.sleep(0)  # a flood of one topic must not hold the loop from the others
                try:
                    items = decode_items(opts["type"], data, opts)
                except HdtfusionError as exc:
                    skipped += 1
                    if skipped <= 5 or skipped % 1000 == 0:
                        log.warning(
                            "ros2 %s: message skipped (%s; first bytes %s; %d so far)",
                            opts["topic"], exc, data[:32].hex(), skipped,
                        )  # fmt: skip
                    continue
                for item in items:
                    item.dropped = inbox.dropped
                    yield item
    finally:
        reader.close()
        if inbox.dropped:
            log.warning(
                "ros2 %s: %d message(s) dropped, the oldest first: they came faster than read",
                opts["topic"],
                inbox.dropped,
            )


class Inbox:
    """Messages from a DDS receive thread to the session's event loop: bounded, the oldest dropped first.

    The receive thread appends under a lock and wakes the loop only when the inbox was empty, so a
    flood of one topic costs the loop one wake-up per batch, not one callback per message, and its
    memory stays :attr:`maxlen` messages (each call of ``loop.call_soon_threadsafe`` queued a
    callback: 50,000 messages held the loop for 25 s and kept 54 MB).

    Parameters
    ----------
    loop : asyncio.AbstractEventLoop
        The loop that takes the messages.
    maxlen : int
        The most messages held.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, maxlen: int = 4096) -> None:
        self._loop = loop
        self._queue: deque = deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self._ready = asyncio.Event()
        self._waking = False
        #: Messages dropped so far (the oldest, when the inbox was full).
        self.dropped = 0

    @property
    def maxlen(self) -> int:
        """The most messages held."""
        return self._queue.maxlen or 0

    def put(self, data: bytes) -> None:
        """Append a message (from any thread); drop the oldest when full.

        Parameters
        ----------
        data : bytes
            The message.
        """
        with self._lock:
            if len(self._queue) == self._queue.maxlen:
                self.dropped += 1
            self._queue.append(data)
            if self._waking:
                return
            self._waking = True
        self._loop.call_soon_threadsafe(self._ready.set)

    async def take(self) -> list[bytes]:
        """Wait for messages and return all of those held, oldest first.

        Returns
        -------
        list of bytes
            The messages.
        """
        await self._ready.wait()
        with self._lock:
            self._ready.clear()
            self._waking = False
            out = list(self._queue)
            self._queue.clear()
        return out


def _source_defaults(options: dict) -> dict:
    opts = dict(options)
    t = opts["type"] = _full_type(opts.get("type", ""))
    if t == "hdtfusion_msgs/msg/SignalChunk":
        opts.setdefault("stream", opts["topic"].rstrip("/").rsplit("/", 1)[-1])
        return opts
    system = opts.setdefault("system", "kinect" if t.endswith("MarkerArray") else "xsens")
    opts.setdefault("role", "reference" if system == "kinect" else "moving")
    opts.setdefault("stream", "markerless" if system == "kinect" else "inertial")
    return opts


def _full_type(t: str) -> str:
    return t if "/msg/" in t or t.count("/") != 1 else t.replace("/", "/msg/")


def _check_source(options: dict, key: str) -> dict:
    def topic(value, where):
        try:
            dds_topic(value)
        except ConfigError as exc:
            raise ConfigError(exc.message, key=where) from exc
        return value

    def body(value, where):
        if value in ("all", "nearest") or (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            return value
        raise ConfigError(f"expected all, nearest or a body id, got {value!r}", key=where)

    spec = {
        "topic": topic,
        "type": S.one_of(*SOURCE_TYPES, *(t.replace("/msg/", "/") for t in SOURCE_TYPES)),
        "system": S.one_of("kinect", "xsens"),
        "role": S.one_of("reference", "moving"),
        "body": body,
        "stream": S.string,
        "frame_id": S.string,
        "reliability": S.one_of("reliable", "best_effort"),
        "domain_id": check_domain_id,
        "scope": S.one_of(*SCOPES),
    }
    opts = S.check_options(options, spec, key)
    for needed in ("topic", "type"):
        if needed not in opts:
            raise ConfigError(f"a ros2 source needs a {needed}", key=f"{key}.{needed}")
    return opts


ros2_source.check_options = _check_source  # type: ignore[attr-defined]
#: A source without a ``name`` is named after its topic (``/xsens/skeleton`` -> ``xsens_skeleton``).
ros2_source.default_name = lambda opts: str(opts.get("topic", "ros2")).strip("/").replace("/", "_") or "ros2"  # type: ignore[attr-defined]
#: The session options (``session.ros2``) a ``ros2`` source takes as its defaults.
ros2_source.session_options = ("ros2", ("domain_id", "scope"))  # type: ignore[attr-defined]

__all__ = [
    "DEFAULT_PUBLISH",
    "PUBLISH",
    "SOURCE_TYPES",
    "Inbox",
    "Publisher",
    "Ros2Sink",
    "codec_for",
    "decode_items",
    "exposure_notice",
    "nearest_body",
    "ros2_source",
    "shared_graph",
]
