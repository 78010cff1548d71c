"""One DDS participant on a ROS 2 graph (Eclipse Cyclone DDS), raw CDR in and out.

hdtfusion's messages are encoded and decoded by the MCAP adapter's codecs, from the same ``.msg``
definitions; Cyclone DDS carries the bytes. Each topic's DDS type is still declared to Cyclone (an
``IdlStruct`` built from those definitions, under ROS 2's type name) so that its discovery data and
type information are the ones a ROS 2 node expects; the bytes written are ours, never re-encoded.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hdtfusion.adapters.mcap_io.messages import DEFINITIONS
from hdtfusion.adapters.mcap_io.ros2msg import parse_definition

from hdtfusion.errors import ConfigError, HdtfusionError, require

from .names import QosProfile, dds_topic, dds_type, ros_topic, ros_type

log = logging.getLogger(__name__)

SCOPES = ("machine", "network")


def cyclonedds():
    """Return the ``cyclonedds`` module, or :class:`~hdtfusion.MissingExtraError` naming ``hdtfusion[ros2]``."""
    return require("cyclonedds", "ros2", "a ROS 2 graph over DDS")


#: Cyclone DDS's log categories (``dds_set_log_mask``): fatal 1, error 2, warning 4.
_DDS_LC_FATAL_ERROR = 3
_quiet_done = False


def quiet_peer_warnings() -> bool:
    """Keep Cyclone DDS's warnings off stderr (its errors and fatal messages stay), once a process.

    A peer that sends malformed samples made Cyclone print hundreds of raw ``recv: malformed packet
    received from vendor ...`` lines over the session's output; the library offers no log sink to
    route them through Python's logging, only a mask, so the warnings are masked and one line of
    hdtfusion's log says so. ``HDTFUSION_DDS_WARNINGS=1`` keeps them.

    Returns
    -------
    bool
        Whether the mask was set now.
    """
    global _quiet_done
    if _quiet_done or os.environ.get("HDTFUSION_DDS_WARNINGS"):
        return False
    _quiet_done = True
    try:
        import ctypes

        from cyclonedds.internal import load_cyclonedds

        lib = load_cyclonedds()
        lib.dds_set_log_mask.argtypes = [ctypes.c_uint32]
        lib.dds_set_log_mask(_DDS_LC_FATAL_ERROR)
    except (ImportError, AttributeError, OSError) as exc:  # another build of the library: its defaults
        log.debug("Cyclone DDS warnings stay on stderr (%s)", exc)
        return False
    log.info(
        "Cyclone DDS warnings (malformed packets from peers among them) are masked; HDTFUSION_DDS_WARNINGS=1 shows them"
    )
    return True


def config_xml(scope: str) -> str | None:
    """Return the Cyclone DDS configuration of a scope.

    ``machine`` keeps every participant on the loopback interface, without multicast, discovering its
    peers by unicast on 127.0.0.1 (participant indices allotted automatically, so that up to 20
    processes of a host find each other); ``network`` (None) leaves Cyclone's defaults: the host's best
    interface and multicast discovery.

    Parameters
    ----------
    scope : str
        ``machine`` or ``network``.

    Returns
    -------
    str or None
        The XML (None: Cyclone's defaults, or ``CYCLONEDDS_URI``).
    """
    if scope == "network":
        return None
    if scope != "machine":
        raise ConfigError(f"expected one of {list(SCOPES)}, got {scope!r}", key="scope")
    return (
        "<CycloneDDS><Domain Id='any'>"
        "<General><Interfaces><NetworkInterface name='lo'/></Interfaces>"
        "<AllowMulticast>false</AllowMulticast></General>"
        # one receive thread, and data handed to the readers by it rather than by a delivery-queue
        # thread: fewer thread hops per message on a small machine (benchmarks/ros2_session.py)
        "<Internal><MultipleReceiveThreads>false</MultipleReceiveThreads>"
        "<SynchronousDeliveryPriorityThreshold>0</SynchronousDeliveryPriorityThreshold></Internal>"
        "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>"
        "<Peers><Peer Address='127.0.0.1'/></Peers></Discovery>"
        "</Domain></CycloneDDS>"
    )


def check_domain_id(value: Any, key: str) -> int:
    """Return a ROS domain id (``ROS_DOMAIN_ID``): an integer in 0-232, else a ConfigError at ``key``.

    Parameters
    ----------
    value : Any
        The domain id given.
    key : str
        Its key path, named by the error.

    Returns
    -------
    int
        The domain id.
    """
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 232:
        raise ConfigError(f"expected a ROS domain id in 0-232, got {value!r}", key=key)
    return value


_PRIMITIVE_IDL: dict[str, Any] = {}
_IDL_TYPES: dict[str, type] = {}


def idl_type(type_name: str, definitions: dict | None = None) -> type:
    """Return the Cyclone ``IdlStruct`` of a message type, named as ROS 2 names it.

    The Cyclone ``IdlStruct`` of a message type (``pkg/msg/Type`` or ``pkg/Type``), named as ROS 2
    names it on DDS, built once per process from its definition: hdtfusion's own (the MCAP adapter's
    ``DEFINITIONS``), or ``definitions`` as :func:`~hdtfusion.adapters.mcap_io.ros2msg.parse_schema`
    returns them (a recording's embedded schema).

    Parameters
    ----------
    type_name : str
        The message type.
    definitions : dict, optional
        Its definitions, when it is not one of hdtfusion's.

    Returns
    -------
    type
        The ``IdlStruct`` class.
    """
    from cyclonedds.idl import make_idl_struct
    from cyclonedds.idl import types as T

    if not _PRIMITIVE_IDL:
        _PRIMITIVE_IDL.update(
            {
                "bool": bool,
                "byte": T.uint8,
                "char": T.uint8,
                "int8": T.int8,
                "uint8": T.uint8,
                "int16": T.int16,
                "uint16": T.uint16,
                "int32": T.int32,
                "uint32": T.uint32,
                "int64": T.int64,
                "uint64": T.uint64,
                "float32": T.float32,
                "float64": T.float64,
                "string": str,
                "wstring": str,
            }
        )
    plain = type_name.replace("/msg/", "/")
    hit = _IDL_TYPES.get(plain)
    if hit is not None:
        return hit
    if definitions is not None and plain in definitions:
        fields_of = definitions[plain]
    elif plain in DEFINITIONS:
        fields_of = parse_definition(DEFINITIONS[plain], plain.split("/")[0])
    else:
        raise ConfigError(f"hdtfusion has no definition of the message type {type_name!r}; known: {known_types()}")
    fields: dict[str, Any] = {}
    seq, arr = T.sequence, T.array  # generic at run time (Cyclone's IDL annotations)
    for f in fields_of:
        base = _PRIMITIVE_IDL.get(f.type) or idl_type(f.type, definitions)
        fields[f.name] = base if f.array is None else seq[base] if f.array < 0 else arr[base, f.array]  # type: ignore[misc]
    cls = make_idl_struct(plain.split("/")[1] + "_", dds_type(plain), fields)
    _IDL_TYPES[plain] = cls
    return cls


def known_types() -> list[str]:
    """Return the ROS 2 message types hdtfusion can publish and decode (``pkg/msg/Type``).

    Returns
    -------
    list of str
        As above.
    """
    return sorted(t.replace("/", "/msg/") for t in DEFINITIONS)


#: The history a reader keeps whatever its profile's depth: what arrives in one burst (the repair of a
#: lost datagram, the samples that came while Python's thread waited for the interpreter) is held
#: until the callback takes it, not overwritten. A reader's depth plays no part in QoS matching.
READER_DEPTH = 1000


def _qos(profile: QosProfile, depth: int | None = None):
    from cyclonedds.qos import Policy, Qos

    return Qos(
        Policy.Reliability.Reliable(100_000_000) if profile.reliable else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if profile.transient_local else Policy.Durability.Volatile,
        Policy.History.KeepLast(depth or profile.depth),
    )


@dataclass(frozen=True)
class Endpoint:
    """A reader or writer seen on the graph: its ROS 2 topic and type, and which kind it is."""

    topic: str
    type: str
    kind: str  # "publisher" or "subscriber"
    participant: str


class Writer:
    """Publishes serialized messages (CDR with the encapsulation header) on one topic."""

    def __init__(
        self, graph: Graph, topic: str, type_name: str, qos: QosProfile, definitions: dict | None = None
    ) -> None:
        from cyclonedds.pub import DataWriter

        self.topic, self.type, self.qos = topic, type_name, qos
        self._participant = graph.participant
        self._dds = DataWriter(graph.participant, graph.topic(topic, type_name, definitions), _qos(qos))

    def write(self, data: bytes, stamp_ns: int | None = None) -> None:
        """Send one message as it is (no padding added: the bytes rosbags writes for it).

        ``stamp_ns`` is the DDS source timestamp (Unix ns), now when None.

        Parameters
        ----------
        data : bytes
            The serialized message (CDR).
        stamp_ns : int, optional
            As above.
        """
        from cyclonedds._clayer import ddspy_write, ddspy_write_ts

        ret = ddspy_write(self._dds._ref, data) if stamp_ns is None else ddspy_write_ts(self._dds._ref, data, stamp_ns)
        if ret < 0:
            raise HdtfusionError(f"DDS write on {self.topic} failed (return code {ret})")

    def flush(self, timeout_s: float = 1.0) -> bool:
        """Wait until every matched reliable reader has acknowledged what was written (or ``timeout_s``).

        True when all did.

        Parameters
        ----------
        timeout_s : float
            Seconds to wait at most.

        Returns
        -------
        bool
            As above.
        """
        from cyclonedds.util import duration

        try:
            return bool(self._dds.wait_for_acks(duration(seconds=timeout_s)))
        except Exception:  # a timeout is reported as an exception by some versions
            return False

    def wait_matched(self, timeout_s: float = 10.0) -> bool:
        """Wait until the writer reaches at least one reader on the graph, at most ``timeout_s``; True when it does.

        A blocking wait on the writer's publication-matched status (a DDS waitset), woken by Cyclone when a
        reader is matched.

        Parameters
        ----------
        timeout_s : float
            Seconds to wait at most.

        Returns
        -------
        bool
            As above.
        """
        from cyclonedds.core import DDSStatus, WaitSet
        from cyclonedds.util import duration

        if self._dds.get_matched_subscriptions():
            return True
        self._dds.set_status_mask(DDSStatus.PublicationMatched)
        ws = WaitSet(self._participant)
        ws.attach(self._dds)
        end = time.monotonic() + timeout_s
        try:
            while not self._dds.get_matched_subscriptions():
                left = end - time.monotonic()
                if left <= 0:
                    return False
                ws.wait(duration(seconds=left))
                self._dds.take_status(DDSStatus.PublicationMatched)
            return True
        finally:
            ws.detach(self._dds)


class Reader:
    """A subscription to one topic that hands each message's bytes to a callback.

    Hands each message of one topic to ``callback(data, source_stamp_ns)`` as it arrives (from a
    Cyclone DDS thread).
    """

    def __init__(
        self, graph: Graph, topic: str, type_name: str, qos: QosProfile, callback: Callable[[bytes, int], None]
    ) -> None:
        from cyclonedds.core import Listener
        from cyclonedds.sub import DataReader

        self.topic, self.type = topic, type_name
        self._callback = callback
        self._dds: Any = None
        self._lock = threading.Lock()
        listener = Listener(on_data_available=lambda _reader: self._take())
        dds = DataReader(graph.participant, graph.topic(topic, type_name), _qos(qos, READER_DEPTH), listener)
        with self._lock:
            self._dds = dds
        self._take()  # what arrived while the reader was being made (a latched topic's sample)

    def _take(self) -> None:
        from cyclonedds._clayer import ddspy_take
        from cyclonedds.core import InstanceState, SampleState, ViewState

        with self._lock:  # one taker at a time, and none before the reader exists
            if self._dds is None:
                return
            while True:
                samples = ddspy_take(self._dds._ref, SampleState.Any | ViewState.Any | InstanceState.Any, 64)
                if isinstance(samples, int):
                    log.warning("DDS take on %s failed (return code %d)", self.topic, samples)
                    return
                for data, info in samples:
                    if info.valid_data:
                        try:
                            self._callback(bytes(data), info.source_timestamp)
                        except Exception:  # a callback's error must not kill Cyclone's thread
                            log.exception("handling a message of %s", self.topic)
                if len(samples) < 64:
                    return

    def close(self) -> None:
        """Stop calling back (the DDS reader goes with its participant).

        The listener is removed outside the lock: Cyclone waits for a callback in progress, which
        waits for the lock, so removing it under the lock deadlocked a recording stopped while
        messages came in.
        """
        with self._lock:
            dds, self._dds = self._dds, None
        if dds is not None:
            dds.set_listener(None)


class Graph:
    """A DDS domain participant that speaks ROS 2's mapping.

    Parameters
    ----------
    domain_id : int
        The ROS domain (``ROS_DOMAIN_ID``), 0-232.
    scope : {"machine", "network"}
        ``machine`` (default) keeps the traffic on this host (:func:`config_xml`); ``network`` uses
        the host's interfaces. A ``CYCLONEDDS_URI`` in the environment wins over both.
    """

    def __init__(self, domain_id: int = 0, scope: str = "machine") -> None:
        cyclonedds()
        quiet_peer_warnings()
        from cyclonedds.domain import Domain, DomainParticipant

        check_domain_id(domain_id, "domain_id")
        xml = config_xml(scope)
        self.domain_id, self.scope = domain_id, scope
        user = os.environ.get("CYCLONEDDS_URI")
        self._domain = None
        if user:
            self.configuration = f"CYCLONEDDS_URI from the environment ({user})"
        elif xml is None:
            self.configuration = "Cyclone DDS defaults: the host's interfaces, multicast discovery"
        else:
            self.configuration = "loopback only (lo, no multicast, unicast discovery on 127.0.0.1)"
            self._domain = _domain(Domain, domain_id, xml)
        self.participant = DomainParticipant(domain_id)
        self._topics: dict[str, Any] = {}
        self._lock = threading.Lock()
        #: Whether the session has said who can reach this participant (see ``live.exposure_notice``).
        self.announced = False

    def topic(self, ros_name: str, type_name: str, definitions: dict | None = None):
        """Return the DDS topic of a ROS 2 topic (created once per participant).

        Parameters
        ----------
        ros_name : str
            The ROS 2 topic.
        type_name : str
            Its message type.
        definitions : dict, optional
            The type's definitions, when it is not one of hdtfusion's.

        Returns
        -------
        cyclonedds.topic.Topic
            The DDS topic.
        """
        from cyclonedds.topic import Topic

        with self._lock:
            hit = self._topics.get(ros_name)
            cls = idl_type(type_name, definitions)
            if hit is None:
                hit = self._topics[ros_name] = Topic(self.participant, dds_topic(ros_name), cls)
            elif hit.data_type is not cls:
                raise ConfigError(f"topic {ros_name} already carries {hit.data_type.__name__}, not {type_name}")
            return hit

    def writer(self, topic: str, type_name: str, qos: QosProfile, definitions: dict | None = None) -> Writer:
        """Return a writer of ``topic`` (see :class:`Writer`).

        Parameters
        ----------
        topic : str
            The ROS 2 topic.
        type_name : str
            Its message type.
        qos : QosProfile
            The writer's QoS.
        definitions : dict, optional
            The type's definitions, when it is not one of hdtfusion's.

        Returns
        -------
        Writer
            The writer.
        """
        return Writer(self, topic, type_name, qos, definitions)

    def reader(self, topic: str, type_name: str, qos: QosProfile, callback: Callable[[bytes, int], None]) -> Reader:
        """Return a reader of ``topic`` that calls ``callback(data, source_stamp_ns)`` (see :class:`Reader`).

        Parameters
        ----------
        topic : str
            The ROS 2 topic.
        type_name : str
            Its message type.
        qos : QosProfile
            The reader's QoS.
        callback : callable
            ``callback(data, source_stamp_ns)``.

        Returns
        -------
        Reader
            The reader.
        """
        return Reader(self, topic, type_name, qos, callback)

    def endpoints(self) -> list[Endpoint]:
        """Return the ROS 2 readers and writers discovered so far.

        The ROS 2 topics' readers and writers discovered so far (DDS built-in discovery), this
        participant's own left out; endpoints of other DDS topics (services, plain DDS) are skipped.

        Returns
        -------
        list of Endpoint
            As above.
        """
        from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription

        own = str(self.participant.guid)
        out = []
        for kind, builtin in (("publisher", BuiltinTopicDcpsPublication), ("subscriber", BuiltinTopicDcpsSubscription)):
            reader = BuiltinDataReader(self.participant, builtin)
            for ep in reader.read(N=4096):
                name, tname = ros_topic(ep.topic_name), ros_type(ep.type_name)
                if name is None or str(ep.participant_key) == own:
                    continue
                out.append(Endpoint(name, tname or ep.type_name, kind, str(ep.participant_key)))
        return out

    def wildcard_ports(self) -> list[int]:
        """Return the UDP ports this process has bound on every interface (0.0.0.0 or ::), read from ``/proc`` (Linux).

        Empty where that cannot be read.

        Returns
        -------
        list of int
            As above.
        """
        return sorted({port for addr, port in bound_udp() if addr in ("0.0.0.0", "::")})


_DOMAINS: dict[int, Any] = {}


def _domain(Domain, domain_id: int, xml: str):
    """One configured Cyclone domain per id and process (a second ``Domain`` of an id is refused)."""
    hit = _DOMAINS.get(domain_id)
    if hit is None:
        hit = _DOMAINS[domain_id] = Domain(domain_id, xml)
    return hit


def bound_udp(pid: int | None = None) -> list[tuple[str, int]]:
    """Return the UDP sockets a process has open, from ``/proc``.

    ``(address, port)`` of the UDP sockets a process (this one by default) has open, from
    ``/proc/<pid>/fd`` and ``/proc/net/udp{,6}``; empty where ``/proc`` is not there.

    Parameters
    ----------
    pid : int, optional
        The process.

    Returns
    -------
    list of (str, int)
        As above.
    """
    pid = os.getpid() if pid is None else pid
    try:
        inodes = set()
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    except OSError:
        return []
    out = []
    for table, v6 in (("/proc/net/udp", False), ("/proc/net/udp6", True)):
        try:
            with open(table) as fh:
                rows = fh.read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            if len(cols) > 9 and cols[9] in inodes:
                hex_addr, hex_port = cols[1].split(":")
                out.append((_address(hex_addr, v6), int(hex_port, 16)))
    return out


def _address(hex_addr: str, v6: bool) -> str:
    raw = bytes.fromhex(hex_addr)
    if not v6:
        return ".".join(str(b) for b in raw[::-1])
    import ipaddress

    words = b"".join(raw[k : k + 4][::-1] for k in range(0, 16, 4))
    return str(ipaddress.IPv6Address(words))


__all__ = [
    "SCOPES",
    "Endpoint",
    "Graph",
    "Reader",
    "Writer",
    "bound_udp",
    "check_domain_id",
    "config_xml",
    "idl_type",
    "known_types",
]
