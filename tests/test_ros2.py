"""The ROS 2 adapter: ROS 2's DDS mapping, the bytes on the graph against rosbags, QoS, the
loopback scope, the live source and sink, and the ``hdtfusion ros2`` commands, on real Cyclone DDS
participants confined to this host (no ROS installation, no network)."""

import json
import math
import os
import signal
import struct
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest
from hdtfusion.adapters.ros2 import names as N
from hypothesis import given
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion.errors import ConfigError, MissingExtraError

# --- the names: no DDS library needed -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("ros", "dds"),
    [
        ("/tf", "rt/tf"),
        ("/tf_static", "rt/tf_static"),
        ("tf", "rt/tf"),
        ("/diagnostics", "rt/diagnostics"),
        ("/hdtfusion/aligned_skeleton", "rt/hdtfusion/aligned_skeleton"),
        ("/body_tracking_data", "rt/body_tracking_data"),
        ("/cell_1/robot/joint_states", "rt/cell_1/robot/joint_states"),
        ("/_private/x2", "rt/_private/x2"),
    ],
)
def test_topic_names_follow_the_ros2_mapping(ros, dds):
    assert N.dds_topic(ros) == dds
    assert N.ros_topic(dds) == (ros if ros.startswith("/") else "/" + ros)


@pytest.mark.parametrize("bad", ["", "/", "//tf", "/tf/", "/1tf", "/t f", "~/tf", "/{ns}/tf", "/a__b", None])
def test_names_ros2_refuses_are_refused(bad):
    with pytest.raises(ConfigError, match="not a ROS 2 topic name"):
        N.dds_topic(bad)


@pytest.mark.parametrize(
    ("ros", "dds"),
    [
        ("tf2_msgs/msg/TFMessage", "tf2_msgs::msg::dds_::TFMessage_"),
        ("tf2_msgs/TFMessage", "tf2_msgs::msg::dds_::TFMessage_"),
        ("hiros_skeleton_msgs/msg/StampedSkeleton", "hiros_skeleton_msgs::msg::dds_::StampedSkeleton_"),
        ("visualization_msgs/msg/MarkerArray", "visualization_msgs::msg::dds_::MarkerArray_"),
        ("diagnostic_msgs/msg/DiagnosticArray", "diagnostic_msgs::msg::dds_::DiagnosticArray_"),
        ("example_interfaces/action/Fibonacci_Feedback", "example_interfaces::action::dds_::Fibonacci_Feedback_"),
        ("a/b/c/Deep", "a::b::c::dds_::Deep_"),
    ],
)  # fmt: skip
def test_type_names_follow_the_ros2_mapping(ros, dds):
    assert N.dds_type(ros) == dds
    assert N.ros_type(dds) == (ros if ros.count("/") > 1 else ros.replace("/", "/msg/"))


def test_other_dds_names_are_not_ros2_topics_or_types():
    assert N.ros_topic("rq/add_two_intsRequest") is None and N.ros_topic("DCPSParticipant") is None
    assert N.ros_type("plain_struct") is None and N.ros_type("pkg::msg::Type_") is None
    with pytest.raises(ConfigError, match="not a ROS 2 message type"):
        N.dds_type("TFMessage")


_token = st.from_regex(r"[A-Za-z][A-Za-z0-9]{0,6}(_[A-Za-z0-9]{1,4})?", fullmatch=True)


@given(st.lists(_token, min_size=1, max_size=4), st.lists(_token, min_size=3, max_size=4))
def test_names_map_there_and_back(topic_parts, type_parts):
    topic = "/" + "/".join(topic_parts)
    assert N.ros_topic(N.dds_topic(topic)) == topic
    ros_type = "/".join(type_parts)
    assert N.ros_type(N.dds_type(ros_type)) == ros_type


def test_qos_table():
    assert N.qos_for("/tf") == N.QosProfile(reliable=True, transient_local=False, depth=10)
    assert N.qos_for("/tf_static") == N.QosProfile(reliable=True, transient_local=True, depth=1)
    assert N.qos_for("/xsens/skeleton", "best_effort") == N.QosProfile(reliable=False, depth=5)
    with pytest.raises(ConfigError, match="best_effort"):
        N.qos_for("/x", "sometimes")


# --- on a graph -----------------------------------------------------------------------------------------
cyclonedds = pytest.importorskip("cyclonedds", reason="the [ros2] extra (cyclonedds) is not installed")
rosbags_typesys = pytest.importorskip("rosbags.typesys", reason="rosbags (a dev dependency) is not installed")

from hdtfusion.adapters.mcap_io import messages as M  # noqa: E402
from hdtfusion.adapters.mcap_io.typed import MessageWriter  # noqa: E402
from hdtfusion.adapters.ros2 import graph as G  # noqa: E402
from hdtfusion.adapters.ros2 import live as L  # noqa: E402

from .helpers import rosbags_typestore  # noqa: E402


def _domain(offset: int) -> int:
    """A ROS domain of this test alone: xdist workers (and tests) never share one."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    return 100 + (int(worker[2:] or 0) * 31 + offset) % 130


@pytest.fixture(scope="module")
def graph():
    return L.shared_graph(_domain(0), "machine")


@pytest.fixture(scope="module")
def typestore():
    return rosbags_typestore()


class _Inbox:
    """What a reader of a topic received, with a wait for a count."""

    def __init__(self) -> None:
        self.items: list[tuple[bytes, float]] = []
        self._cv = threading.Condition()

    def __call__(self, data: bytes, stamp_ns: int) -> None:
        with self._cv:
            self.items.append((data, time.time()))
            self._cv.notify_all()

    def wait(self, n: int, timeout: float = 10.0) -> list[bytes]:
        with self._cv:
            assert self._cv.wait_for(lambda: len(self.items) >= n, timeout), f"{len(self.items)} of {n} arrived"
            return [d for d, _ in self.items]


def _wait_matched(writer, timeout=60.0):
    """Until Cyclone says a reader is matched (its publication-matched event); the bound only keeps
    a broken graph from hanging the suite."""
    assert writer.wait_matched(timeout), f"no reader matched {writer.topic}"


def _publish_all(pub: MessageWriter) -> None:
    """One of every message hdtfusion publishes, through the encoders MCAP recordings use."""
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(23, 3))
    pos[4] = np.nan
    skel = hf.Skeleton(np.arange(23), pos, 1767254400.25, "xsens", rng.random(23), skeleton_id=1)
    T = hf.Transform.from_quaternion([0.1, -0.2, 0.3, 0.9], [1.0, 2.0, -0.5])
    pub.write_skeleton("/t/skeleton", skel)
    pub.write_transforms([("depth_camera_link", "inertial", T)], 1767254400.5)
    pub.write_transforms([("world", "depth_camera_link", T)], 1767254400.0, static=True)
    pub.write_skeleton_markers("/t/markers", skel, [(0, 1), (1, 2), (3, 4)], ns="aligned", color=(0.2, 0.4, 1, 1))
    pub.write_signal(
        "/t/ecg", sensor="Polar H10", unit="uV", sample_rate=130.0, stamps=[1.0, 1.5], values=[12.0, -7.5], gaps=1
    )
    pub.write_indicators("/t/ergonomics", 1767254401.0, ["rula", "reba"], [3.0, math.nan], source="ergonomics")
    pub.write_diagnostics("/diagnostics", 1767254401.0, [(0, "hdtfusion: alignment", "aligned", {"rms_m": "0.01"})])


def test_every_message_published_is_the_bytes_rosbags_writes(graph, typestore):
    """For every type the sink publishes, the bytes a DDS reader receives equal rosbags'
    ``serialize_cdr`` of the same message; the DDS type declared for the topic (an IdlStruct built
    from the same .msg text) reads and writes those bytes identically; and one message built by hand
    in rosbags is exactly what hdtfusion sent."""
    topics = {
        "/t/skeleton": M.ROS_NAMES["StampedSkeleton"],
        "/tf": M.ROS_NAMES["TFMessage"],
        "/tf_static": M.ROS_NAMES["TFMessage"],
        "/t/markers": M.ROS_NAMES["MarkerArray"],
        "/t/ecg": M.ROS_NAMES["SignalChunk"],
        "/t/ergonomics": M.ROS_NAMES["Indicators"],
        "/diagnostics": M.ROS_NAMES["DiagnosticArray"],
    }
    inboxes = {t: _Inbox() for t in topics}
    readers = [graph.reader(t, ty, N.qos_for(t), inboxes[t]) for t, ty in topics.items()]
    pub = L.Publisher(graph)
    for t, ty in topics.items():
        _wait_matched(pub.writer(t, ty))
    _publish_all(pub)
    for t, ty in topics.items():
        (data,) = inboxes[t].wait(1)
        msg = typestore.deserialize_cdr(data, ty)
        assert bytes(typestore.serialize_cdr(msg, ty)) == data, t
        idl = G.idl_type(ty)
        assert G.idl_type(ty).__idl_typename__ == N.dds_type(ty)
        assert idl.deserialize(data).serialize() == data, t
    tf = typestore.types["tf2_msgs/msg/TFMessage"]
    ts_ = typestore.types["geometry_msgs/msg/TransformStamped"]
    hdr = typestore.types["std_msgs/msg/Header"]
    tm = typestore.types["builtin_interfaces/msg/Time"]
    tr = typestore.types["geometry_msgs/msg/Transform"]
    v3 = typestore.types["geometry_msgs/msg/Vector3"]
    q = typestore.types["geometry_msgs/msg/Quaternion"]
    T = hf.Transform.from_quaternion([0.1, -0.2, 0.3, 0.9], [1.0, 2.0, -0.5])
    x, y, z, w = T.as_quat_tuple()
    by_hand = tf(
        transforms=[
            ts_(
                header=hdr(stamp=tm(sec=1767254400, nanosec=500_000_000), frame_id="depth_camera_link"),
                child_frame_id="inertial",
                transform=tr(translation=v3(x=1.0, y=2.0, z=-0.5), rotation=q(x=x, y=y, z=z, w=w)),
            )
        ]
    )
    assert bytes(typestore.serialize_cdr(by_hand, "tf2_msgs/msg/TFMessage")) == inboxes["/tf"].wait(1)[0]
    for r in readers:
        r.close()


def test_writers_use_ros2s_qos_and_tf_static_reaches_late_joiners(graph):
    from cyclonedds.qos import Policy

    pub = L.Publisher(graph)
    T = hf.Transform.from_quaternion([0, 0, 0, 1], [0.5, 0, 0])
    pub.write_transforms([("world", "cam_late", T)], 10.0, static=True)
    pub.write_transforms([("cam_late", "inertial", T)], 10.0)
    static_q = pub.writer("/tf_static", M.ROS_NAMES["TFMessage"])._dds.get_qos()
    tf_q = pub.writer("/tf", M.ROS_NAMES["TFMessage"])._dds.get_qos()
    assert Policy.Durability.TransientLocal in static_q and Policy.History.KeepLast(1) in static_q
    assert Policy.Durability.Volatile in tf_q and Policy.History.KeepLast(10) in tf_q
    assert isinstance(static_q[Policy.Reliability], type(Policy.Reliability.Reliable(0)))
    late, late_tf = _Inbox(), _Inbox()
    r1 = graph.reader("/tf_static", M.ROS_NAMES["TFMessage"], N.STATIC, late)  # joins after the write
    r2 = graph.reader("/tf", M.ROS_NAMES["TFMessage"], N.DEFAULT, late_tf)
    assert b"cam_late" in late.wait(1)[0]
    time.sleep(0.3)
    assert late_tf.items == []  # volatile: what was sent before the reader existed is gone
    r1.close(), r2.close()


def test_a_missing_cyclonedds_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "cyclonedds", None)
    with pytest.raises(MissingExtraError, match=r"hdtfusion\[ros2\]") as info:
        G.Graph(_domain(5))
    assert info.value.extra == "ros2"


def test_unknown_types_and_bad_domains_are_refused():
    with pytest.raises(ConfigError, match="no definition of the message type 'sensor_msgs/msg/Imu'"):
        G.idl_type("sensor_msgs/msg/Imu")
    for bad in (-1, 233, True, "0"):
        with pytest.raises(ConfigError, match="domain id"):
            G.Graph(bad)


# --- loopback unless asked ----------------------------------------------------------------------------
_EXPOSURE = textwrap.dedent("""
    import json, sys, time
    from hdtfusion.adapters.ros2 import graph as G, live as L, names as N
    before = set(G.bound_udp())
    g = L.shared_graph(int(sys.argv[1]), sys.argv[2])
    w = g.writer("/exposure", "std_msgs/msg/Header", N.DEFAULT)
    r = g.reader("/exposure", "std_msgs/msg/Header", N.DEFAULT, lambda d, t: None)
    time.sleep(0.5)
    print(json.dumps({"sockets": sorted(set(G.bound_udp()) - before), "notice": L.exposure_notice(g),
                      "configuration": g.configuration}))
""")


def _exposure(domain: int, scope: str, **env) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _EXPOSURE, str(domain), scope],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, **env},
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_machine_scope_binds_loopback_and_names_the_wildcard_ports():
    """Under ``machine`` a participant's sockets are on 127.0.0.1, except those Cyclone DDS binds
    on every interface whatever its configuration: the session names exactly those at start."""
    got = _exposure(_domain(7), "machine")
    sockets = [tuple(s) for s in got["sockets"]]
    assert sockets, "the participant opened no socket"
    wildcard = sorted(p for a, p in sockets if a in ("0.0.0.0", "::"))
    assert all(a in ("127.0.0.1", "0.0.0.0", "::") for a, _ in sockets), sockets
    if wildcard:
        named = [int(p) for p in got["notice"].split("port(s) ")[1].split(" on every")[0].split(", ")]
        assert named == wildcard
        assert "see docs/ros2.md" in got["notice"]
    else:
        assert got["notice"] == f"ROS 2: domain {_domain(7)}, {got['configuration']}"
    assert "loopback only" in got["configuration"] and got["configuration"] in got["notice"]


def test_the_users_cyclonedds_uri_wins_and_is_named(tmp_path):
    xml = tmp_path / "cdds.xml"
    xml.write_text(
        "<CycloneDDS><Domain Id='any'><General><Interfaces><NetworkInterface name='lo'/></Interfaces>"
        "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
        "<Peers><Peer Address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
    )
    got = _exposure(_domain(8), "machine", CYCLONEDDS_URI=f"file://{xml}")
    assert got["configuration"] == f"CYCLONEDDS_URI from the environment (file://{xml})"


def test_network_scope_says_so():
    got = _exposure(_domain(9), "network", CYCLONEDDS_URI="")
    assert "any host of the network can join the graph" in got["notice"]


# --- the live source and sink ---------------------------------------------------------------------------
def test_session_ros2_settings_are_checked_before_anything_starts():
    from hdtfusion.app.live import LiveConfig

    src = {"kind": "ros2", "topic": "/xsens/skeleton", "type": "hiros_skeleton_msgs/msg/StampedSkeleton"}
    cases = [
        ({"session": {"ros2": {"domain_id": 300}}}, "session.ros2.domain_id"),
        ({"session": {"ros2": {"publish": ["tf", "everything"]}}}, "session.ros2.publish[1]"),
        ({"session": {"ros2": {"scope": "planet"}}}, "session.ros2.scope"),
        ({"session": {"ros2": {"static_transforms": [{"parent": "w"}]}}}, "session.ros2.static_transforms[0]"),
        ({"sources": [{**src, "topic": "/bad topic"}]}, "sources[0].topic"),
        ({"sources": [{**src, "type": "sensor_msgs/msg/Imu"}]}, "sources[0].type"),
        ({"sources": [{"kind": "ros2", "type": src["type"]}]}, "sources[0].topic"),
        ({"sources": [{**src, "body": -1}]}, "sources[0].body"),
    ]
    for patch, key in cases:
        data = {"sources": [src], **patch}
        with pytest.raises(ConfigError) as info:
            LiveConfig.from_dict(data)
        assert info.value.key == key, (patch, info.value)


def test_ros2_sources_take_the_sessions_domain_and_are_named_after_their_topics():
    from hdtfusion.app.live import LiveConfig

    cfg = LiveConfig.from_dict(
        {
            "session": {"ros2": {"domain_id": 42, "scope": "machine"}},
            "sources": [
                {"kind": "ros2", "topic": "/body_tracking_data", "type": "visualization_msgs/msg/MarkerArray"},
                {"kind": "ros2", "topic": "/xsens/skeleton", "type": "hiros_skeleton_msgs/msg/StampedSkeleton"},
                {"kind": "ros2", "topic": "/k2", "type": "visualization_msgs/MarkerArray", "domain_id": 3},
            ],
        }
    )
    assert [s.name for s in cfg.sources] == ["body_tracking_data", "xsens_skeleton", "k2"]
    assert [s.options["domain_id"] for s in cfg.sources] == [42, 42, 3]
    assert cfg.ros2 == {"domain_id": 42, "scope": "machine"}


def _kinect_bodies(near_id=7, far_id=2) -> bytes:
    """An Azure Kinect driver MarkerArray: one marker per joint, id = body * 100 + joint."""
    markers = []
    for body, z in ((far_id, 3.5), (near_id, 1.2)):
        for j in range(32):
            markers.append(
                (1767254400.1, "depth_camera_link", "", body * 100 + j, 2, (0.05,) * 3, (1, 1, 1, 1), 0.0,
                 np.array([[0.01 * j, -0.02 * j, z]]))
            )  # fmt: skip
    return _marker_array(markers)


def _marker_array(markers) -> bytes:
    """MarkerArray bytes with each marker's pose at its single point (the driver's layout)."""
    codec = L.codec_for(M.ROS_NAMES["MarkerArray"])
    out = []
    for stamp, frame, ns, mid, mtype, scale, color, _life, pts in markers:
        sec, nsec = M.stamp_to_ros(stamp)
        x, y, z = pts[0]
        out.append(
            {
                "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame},
                "ns": ns, "id": mid, "type": mtype, "action": 0,
                "pose": {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                "scale": dict(zip("xyz", scale)), "color": dict(zip("rgba", map(float, color))),
                "lifetime": {"sec": 0, "nanosec": 0}, "frame_locked": False, "points": [], "colors": [],
                "texture_resource": "", "texture": {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                                                    "format": "", "data": np.zeros(0, np.uint8)},
                "uv_coordinates": [], "text": "", "mesh_resource": "",
                "mesh_file": {"filename": "", "data": np.zeros(0, np.uint8)}, "mesh_use_embedded_materials": False,
            }
        )  # fmt: skip
    return codec.encode("visualization_msgs/MarkerArray", {"markers": out})


def test_a_kinect_marker_array_gives_every_body_the_nearest_or_the_one_asked():
    """Every body by default (the aligner takes the suit's among them), all of one stamp."""
    data = _kinect_bodies(near_id=7, far_id=2)
    opts = L._source_defaults({"topic": "/body_tracking_data", "type": "visualization_msgs/msg/MarkerArray"})
    assert (opts["system"], opts["role"], opts["stream"]) == ("kinect", "reference", "markerless")
    items = L.decode_items(opts["type"], data, opts)
    assert sorted(i.payload.skeleton_id for i in items) == [2, 7] and len({i.stamp for i in items}) == 1
    assert L._check_source({"topic": "/b", "type": opts["type"], "body": "all"}, "s")["body"] == "all"
    (item,) = L.decode_items(opts["type"], data, {**opts, "body": "nearest"})
    skel = item.payload
    assert item.role == "reference" and skel.skeleton_id == 7 and len(skel) == 32
    np.testing.assert_allclose(skel.positions[:, 2], 1.2)
    assert skel.ids.tolist() == list(range(32)) and skel.frame_id == "depth_camera_link"
    assert skel.stamp == pytest.approx(1767254400.1, abs=1e-9)
    (far,) = L.decode_items(opts["type"], data, {**opts, "body": 2})
    np.testing.assert_allclose(far.payload.positions[:, 2], 3.5)
    assert L.decode_items(opts["type"], data, {**opts, "body": 5}) == []


def test_a_ros2_source_logs_a_bad_message_and_goes_on(graph, caplog):
    """A chunk hdtfusion cannot read (4 values for 3 channels) is logged with its first bytes; the
    next chunk still arrives, with its stamps and unit."""
    import asyncio

    topic = "/src_test/ecg"
    ty = M.ROS_NAMES["SignalChunk"]

    async def main():
        gen = L.ros2_source({"topic": topic, "type": ty, "domain_id": graph.domain_id, "name": "x"})
        first = asyncio.ensure_future(gen.__anext__())
        await asyncio.sleep(0.3)  # the reader is made when the generator starts
        pub = L.Publisher(graph)
        w = pub.writer(topic, ty)
        await asyncio.get_running_loop().run_in_executor(None, _wait_matched, w)
        bad = pub.codec(ty).encode(
            "hdtfusion_msgs/SignalChunk",
            {"header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": ""}, "sensor": "s", "unit": "uV",
             "sample_rate": 130.0, "channels": 3, "stamps": np.array([1.0, 2.0]), "values": np.arange(4.0),
             "sensor_stamps_ns": np.zeros(0, np.int64), "gaps": 0},
        )  # fmt: skip
        w.write(bad)
        pub.write_signal(topic, sensor="Polar H10", unit="uV", sample_rate=130.0, stamps=[5.0, 5.5], values=[1.0, 2.0])
        item = await asyncio.wait_for(first, 10)
        await gen.aclose()
        return item, bad

    with caplog.at_level("WARNING"):
        item, bad = asyncio.run(main())
    assert item.kind == "signal" and item.stream == "ecg" and item.stamp == 5.5
    assert item.payload["unit"] == "uV" and item.payload["values"].tolist() == [1.0, 2.0]
    assert bad[:32].hex() in caplog.text and "message skipped" in caplog.text


def test_the_sink_publishes_per_category_with_diagnostics(graph):
    from hdtfusion.aligner import AlignmentStep
    from hdtfusion.streams import Item

    got = {t: _Inbox() for t in ("/tf", "/diagnostics", "/hdtfusion/ergonomics", "/hdtfusion/alignment")}
    types = {"/tf": "TFMessage", "/diagnostics": "DiagnosticArray", "/hdtfusion/ergonomics": "Indicators",
             "/hdtfusion/alignment": "AlignmentStep"}  # fmt: skip
    readers = [graph.reader(t, M.ROS_NAMES[types[t]], N.qos_for(t), got[t]) for t in got]
    sink = L.Ros2Sink(graph.domain_id, "machine", publish=["tf", "indicators", "diagnostics"])
    T = hf.Transform.from_quaternion([0, 0, 0, 1], [1.0, 0, 0])
    step = AlignmentStep(5.0, T, T, None, 0.01, 40, 2)
    for t in ("/tf", "/diagnostics", "/hdtfusion/ergonomics"):
        _wait_matched(sink.publisher.writer(t, M.ROS_NAMES[types[t]]))
    sink.write_item("hdtfusion", Item("ergonomics", "indicators", 5.0, {"names": ["rula"], "values": [4.0]}))
    sink.write_item("xsens", Item("inertial", "skeleton", 5.0, hf.Skeleton([0], [[0, 0, 0]], 5.0, "xsens")))
    sink.write_step(step, "depth_camera_link")
    sink.close()
    tf = got["/tf"].wait(1)[0]
    assert b"depth_camera_link" in tf and b"inertial" in tf
    assert b"rula" in got["/hdtfusion/ergonomics"].wait(1)[0]
    diags = [L.codec_for(M.ROS_NAMES["DiagnosticArray"]).decode("diagnostic_msgs/DiagnosticArray", d)
             for d in got["/diagnostics"].wait(2)]  # fmt: skip
    last = {s["name"]: s for s in diags[-1]["status"]}
    assert last["hdtfusion: alignment"]["level"] == 0 and last["hdtfusion: alignment"]["message"] == "aligned"
    assert {kv["key"] for kv in last["hdtfusion: xsens/inertial"]["values"]} == {"rate_hz", "count"}
    time.sleep(0.2)
    assert got["/hdtfusion/alignment"].items == []  # not asked for
    assert sink.categories == {"tf", "indicators"}
    for r in readers:
        r.close()


# --- the commands ------------------------------------------------------------------------------------------
def _line_containing(proc, text: str, poke, max_pokes: int = 600) -> str:
    """The first line of ``proc``'s stderr that contains ``text``, calling ``poke()`` (a message sent
    again) until the process says it, or ends without saying it; at most ``max_pokes`` times."""
    import threading

    said: list[str] = []
    heard = threading.Event()  # set by the line, or by the end of the process's stderr

    def listen() -> None:
        for line in proc.stderr:
            said.append(line)
            if text in line:
                break
        heard.set()

    threading.Thread(target=listen, daemon=True).start()
    for _ in range(max_pokes):
        poke()
        if heard.wait(0.2):  # (the pace of the pokes, not a limit: the event decides)
            break
    found = [line for line in said if text in line]
    assert found, f"the process did not say {text!r} after {max_pokes} messages: {''.join(said)[-2000:]}"
    return found[0]


def _default_sigint() -> None:
    # a shell without job control starts background jobs with SIGINT ignored, and their children
    # inherit it: the processes these tests stop with SIGINT get Python's own handler back
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _hdtfusion(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "hdtfusion", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
        **kw,
    )


def _cli(*args, **kw):
    return _hdtfusion("ros2", *args, **kw)


def test_ros2_topics_lists_what_the_graph_has(graph):
    pub = L.Publisher(graph)
    pub.write_indicators("/cli/topics_probe", 1.0, ["x"], [1.0])
    proc = _cli("topics", "--domain", str(graph.domain_id), "--wait", "2", "--json")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    rows = {r["topic"]: r for r in json.loads(out)}
    assert rows["/cli/topics_probe"]["type"] == "hdtfusion_msgs/msg/Indicators"
    assert rows["/cli/topics_probe"]["publishers"] >= 1
    assert "loopback only" in err


def test_ros2_echo_prints_one_line_per_message(graph):
    pub = L.Publisher(graph)
    T = hf.Transform.from_quaternion([0, 0, 0, 1], [0.25, 0, 0])
    stop = threading.Event()

    def keep_publishing():
        k = 0
        while not stop.is_set():
            pub.write_transforms([("echo_parent", "echo_child", T)], 100.0 + k)
            k += 1
            stop.wait(0.05)

    th = threading.Thread(target=keep_publishing, daemon=True)
    th.start()
    try:
        proc = _cli("echo", "/tf", "--domain", str(graph.domain_id), "--count", "3", "--timeout", "30")
        out, err = proc.communicate(timeout=60)
    finally:
        stop.set()
        th.join()
    assert proc.returncode == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 3 and all("echo_parent" in ln and "x=0.25" in ln for ln in lines)


def _small_recording(path, seconds=4.0):
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session

    write_session(path, simulate(ScenarioConfig(duration_s=seconds, seed=2, outage_s=0)), progress=False, markers=False)


def test_ros2_play_publishes_the_recorded_bytes_in_order(graph, tmp_path):
    from hdtfusion.adapters.mcap_io import iter_raw

    rec = tmp_path / "r.mcap"
    _small_recording(rec)
    topics = ["/markerless/skeleton", "/xsens/skeleton", "/tf_static"]
    inbox = {t: _Inbox() for t in topics}
    readers = [graph.reader(t, M.ROS_NAMES[("TFMessage" if "tf" in t else "StampedSkeleton")], N.qos_for(t), inbox[t])
               for t in topics]  # fmt: skip
    want = {t: [bytes(m.data) for _, _, m in iter_raw(rec, [t])] for t in topics}
    total = sum(1 for _ in iter_raw(rec))
    proc = _cli("play", str(rec), "--domain", str(graph.domain_id), "--rate", "4", "--wait", "10")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    for t in topics:
        assert inbox[t].wait(len(want[t]), 10) == want[t], t
    assert f"{total:,} messages published" in out  # every topic, the physiology's too
    for r in readers:
        r.close()


def _record_some(graph, proc, topic="/rec/skeleton"):
    """Publish a warm-up skeleton until ``proc`` records it, then 40 more; the 40 sent."""
    pub = L.Publisher(graph)
    w = pub.writer(topic, M.ROS_NAMES["StampedSkeleton"])
    _wait_matched(w, 30)
    rng = np.random.default_rng(1)
    warm = hf.Skeleton(np.arange(23), rng.normal(size=(23, 3)), 1767254399.0, "xsens")
    _line_containing(proc, "first message in", lambda: pub.write_skeleton(topic, warm))
    sent = [hf.Skeleton(np.arange(23), rng.normal(size=(23, 3)), 1767254400.0 + k / 60, "xsens") for k in range(40)]
    for s in sent:
        pub.write_skeleton(topic, s)
    assert w.flush(60), "the recorder did not acknowledge the messages"
    return sent


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ros2_record_with_a_duration_never_replaces_the_old_file_when_interrupted(graph, tmp_path, sig):
    """``record --duration 60 --force`` over an existing file, stopped by a signal after 40
    messages: exit 130, the old file byte for byte, the 40 messages in the partial file beside it
    (the recorder opened the output itself and replaced it at once before)."""
    from hdtfusion.adapters import mcap_io

    out = tmp_path / "rec.mcap"
    out.write_bytes(b"an earlier recording")
    proc = _cli("record", "/force/skeleton", "-o", str(out), "--domain", str(graph.domain_id), "--duration", "60",
                "--force", "--type", "hiros_skeleton_msgs/msg/StampedSkeleton")  # fmt: skip
    sent = _record_some(graph, proc, "/force/skeleton")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert out.read_bytes() == b"an earlier recording"
    partial = tmp_path / "rec.partial.mcap"
    assert f"what was recorded is in {partial}" in err
    got = [s for s in mcap_io.read_skeletons(partial, "/force/skeleton") if s.stamp >= 1767254400.0]
    assert len(got) == len(sent)
    assert mcap_io.recording_status(partial)["ended"].startswith("interrupted by")


def test_ros2_record_refuses_an_existing_output_before_it_waits(tmp_path):
    out = tmp_path / "old.mcap"
    out.write_bytes(b"kept")
    t0 = time.monotonic()
    proc = _cli("record", "/nobody", "-o", str(out), "--domain", str(_domain(21)), "--wait", "30")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "exists; pass --force" in err, err
    assert time.monotonic() - t0 < 25 and out.read_bytes() == b"kept"  # not after waiting 30 s for a publisher


def test_ros2_record_writes_a_readable_recording_even_when_interrupted(graph, tmp_path):
    from hdtfusion.adapters import mcap_io

    out = tmp_path / "rec.mcap"
    proc = _cli("record", "/rec/skeleton", "-o", str(out), "--domain", str(graph.domain_id),
                "--type", "hiros_skeleton_msgs/msg/StampedSkeleton")  # fmt: skip
    pub = L.Publisher(graph)
    w = pub.writer("/rec/skeleton", M.ROS_NAMES["StampedSkeleton"])
    _wait_matched(w, 30)
    # discovery is matched both ways once the recorder has a first message: until then a volatile
    # reader may not know the writer yet, and drops what comes
    rng = np.random.default_rng(1)
    warm = hf.Skeleton(np.arange(23), rng.normal(size=(23, 3)), 1767254399.0, "xsens")
    said = _line_containing(proc, "first message in", lambda: pub.write_skeleton("/rec/skeleton", warm))
    assert "/rec/skeleton: recording" in said
    sent = [hf.Skeleton(np.arange(23), rng.normal(size=(23, 3)), 1767254400.0 + k / 60, "xsens") for k in range(40)]
    for s in sent:
        pub.write_skeleton("/rec/skeleton", s)
    # the recorder has every message once it has acknowledged them all: a reliable reader's data is
    # handed to its callback (which records it) by the receive thread, before the acknowledgement
    assert w.flush(60), "the recorder did not acknowledge the messages"
    proc.send_signal(signal.SIGINT)
    stdout, err = proc.communicate(timeout=60)
    # a recording with no set duration ends with Ctrl-C: complete, under its own name
    assert proc.returncode == 0, err
    assert mcap_io.recording_status(out)["ended"] == "stopped by the user"
    assert not list(tmp_path.glob("*.partial*"))
    got = [s for s in mcap_io.read_skeletons(out, "/rec/skeleton") if s.stamp >= 1767254400.0]  # (the warm-ups out)
    assert len(got) == len(sent)
    for a, b in zip(got, sent):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.stamp == pytest.approx(b.stamp, abs=1e-6)  # nanoseconds in a float of Unix seconds


def test_ros2_commands_refuse_bad_arguments(tmp_path):
    for args, say in [
        (["echo", "/tf", "--count", "0"], "whole number >= 1"),
        (["play", str(tmp_path / "none.mcap")], "No such recording"),
        (["play", "x.mcap", "--rate", "0"], "number > 0"),
        (["topics", "--scope", "planet"], "invalid choice"),
        (["record", "/a b", "-o", str(tmp_path / "o.mcap"), "--type", "std_msgs/msg/Header"], "not a ROS 2 topic"),
        (["echo", "bad topic", "--timeout", "30"], "not a ROS 2 topic name: 'bad topic'"),  # it waited for one
        (["record", "/ok", "/two//slashes", "-o", str(tmp_path / "o.mcap")], "not a ROS 2 topic name"),
    ]:
        proc = _cli(*args, "--domain", str(_domain(20)))
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 2 and say in err, (args, err)


# --- end to end: three processes on one graph ------------------------------------------------------------
@pytest.mark.slow  # three processes at the recorded pace: about 25 s
def test_a_live_session_on_the_graph_publishes_what_align_computes(tmp_path):
    """``ros2 play`` of a recording in one process, ``hdtfusion live`` with ros2 sources and sink in
    a second, ``ros2 record /tf`` in a third: every transform the third receives, composed with the
    recording's /tf_static (world <- camera), equals what ``hdtfusion align`` writes for the same
    recording, to 1e-9, step for step."""
    from hdtfusion.adapters.mcap_io import iter_raw, iter_transforms

    from hdtfusion.app.align_job import align_recording

    rec, aligned, got = tmp_path / "s.mcap", tmp_path / "aligned.mcap", tmp_path / "tf.mcap"
    _small_recording(rec, seconds=10.0)
    align_recording(rec, aligned, progress=False, markers=False)
    want = list(iter_transforms(aligned, ("/tf",)))
    ((_, _, camera, T_world_camera, _),) = list(iter_transforms(rec, ("/tf_static",)))
    domain = _domain(11)
    cfg = tmp_path / "s.yaml"
    cfg.write_text(
        textwrap.dedent(f"""
        session: {{status: false, ros2: {{domain_id: {domain}, publish: [tf, diagnostics]}}}}
        sources:
          - {{kind: ros2, topic: /markerless/skeleton, type: hiros_skeleton_msgs/msg/StampedSkeleton,
              system: kinect, role: reference}}
          - {{kind: ros2, topic: /xsens/skeleton, type: hiros_skeleton_msgs/msg/StampedSkeleton, role: moving}}
        """)
    )
    recorder = _cli("record", "/tf", "-o", str(got), "--domain", str(domain), "--type", "tf2_msgs/msg/TFMessage")
    live = _hdtfusion("live", "--config", str(cfg), "--duration", "120")
    try:
        play = _cli("play", str(rec), "--domain", str(domain), "--wait", "60",
                    "--topic", "/markerless/skeleton", "--topic", "/xsens/skeleton")  # fmt: skip
        out, err = play.communicate(timeout=120)
        assert play.returncode == 0, err
        live.send_signal(signal.SIGINT)  # the session resolves its last steps and publishes them
        live_out, live_err = live.communicate(timeout=60)
        time.sleep(1.0)
    finally:
        for p in (live, recorder):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        try:
            recorder.communicate(timeout=60)
        finally:  # none outlives the test, whatever happened
            for p in (live, recorder):
                if p.poll() is None:
                    p.kill()
    assert f"{len(want)} alignment steps" in live_out, live_err
    for stream, topic in (
        ("markerless_skeleton/markerless", "/markerless/skeleton"),
        ("xsens_skeleton/inertial", "/xsens/skeleton"),
    ):
        assert f"{stream} {sum(1 for _ in iter_raw(rec, [topic])):,}" in live_out, live_out  # none lost on the graph
    assert "did not wait" not in live_out, live_err
    received = list(iter_transforms(got, ("/tf",)))
    assert len(received) == len(want)
    assert {(r[1], r[2]) for r in received} == {(camera, "inertial")}
    for (t_live, _, _, T_live, _), (t_align, _, _, T_align, _) in zip(received, want):
        assert t_live == pytest.approx(t_align, abs=1e-6)  # stamps: nanoseconds in float Unix seconds
        np.testing.assert_allclose(
            (T_world_camera @ T_live).matrix, T_align.matrix, rtol=0, atol=1e-9, err_msg=live_out
        )


def test_the_example_session_file_is_valid():
    from pathlib import Path

    from hdtfusion.app.live import LiveConfig

    cfg = LiveConfig.from_yaml(Path(__file__).parent.parent / "examples" / "ros2_session.yaml")
    assert cfg.ros2["publish"] == ["tf", "aligned_skeleton", "indicators", "diagnostics"]
    assert [s.options["role"] for s in cfg.sources] == ["reference", "moving"]


def test_a_chunk_without_stamps_and_stamps_that_cannot_be_sent_again_are_refused_at_decode():
    """A one-channel chunk with values and no stamps reached the windows (numpy's "zero-size array to
    reduction operation maximum"); a skeleton stamped before 1970 failed at the next DDS write (-3),
    and ``sec=2^31-1, nanosec=999999999`` at re-encoding: each is a ProtocolError at decode naming
    what is wrong, with the bytes."""
    from hdtfusion.adapters.mcap_io.typed import codec_for

    ty = M.ROS_NAMES["SignalChunk"]
    chunk = {"header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": ""}, "sensor": "s", "unit": "uV",
             "sample_rate": 130.0, "channels": 1, "stamps": np.zeros(0), "values": np.arange(4.0),
             "sensor_stamps_ns": np.zeros(0, np.int64), "gaps": 0}  # fmt: skip
    data = codec_for(ty).encode("hdtfusion_msgs/SignalChunk", chunk)
    with pytest.raises(hf.ProtocolError, match="4 values do not make whole samples of 1 channels for 0 stamps"):
        L.decode_items(ty, data, {"stream": "ecg"})
    opts = L._source_defaults({"topic": "/s", "type": M.ROS_NAMES["StampedSkeleton"]})
    for sec, nsec, says in [(-5, 0, "lies before 1970"), (2**31 - 1, 999_999_999, "no ROS time")]:
        skel = M.encode_stamped_skeleton(1.0, "xsens", np.arange(1, 24), np.zeros((23, 3)), None, 0)
        raw = bytearray(skel)
        stamp = struct.pack("<iI", 1, 0)
        for at in (4, raw.index(stamp, 12)):  # the header's stamp and the skeleton's own
            raw[at : at + 8] = struct.pack("<iI", sec, nsec)
        with pytest.raises(hf.ProtocolError, match=says):
            L.decode_items(opts["type"], bytes(raw), opts)
    t = 1767254400.25
    good = M.encode_stamped_skeleton(t, "xsens", np.arange(1, 24), np.zeros((23, 3)), None, 0)
    (item,) = L.decode_items(opts["type"], good, opts)
    assert item.stamp == pytest.approx(t)


def test_an_inbox_keeps_the_newest_messages_and_wakes_the_loop_once_a_batch():
    """A flood of 50,000 messages: each queued a loop callback before (call_soon_threadsafe per
    message), which held the loop for 25 s and 54 MB; now the receive thread wakes the loop only
    when the inbox was empty, and a full inbox drops its oldest message."""
    import asyncio

    async def main():
        loop = asyncio.get_running_loop()
        inbox = L.Inbox(loop, maxlen=1000)
        wakes = []
        real = loop.call_soon_threadsafe
        loop.call_soon_threadsafe = lambda *a: (wakes.append(a[0]), real(*a))[1]  # count the wake-ups
        sent = [k.to_bytes(4, "little") for k in range(50_000)]
        th = threading.Thread(target=lambda: [inbox.put(m) for m in sent])
        th.start()
        await loop.run_in_executor(None, th.join)
        got = await inbox.take()
        return inbox, got, sum(f == inbox._ready.set for f in wakes)

    inbox, got, wakes = asyncio.run(main())
    assert got == [k.to_bytes(4, "little") for k in range(49_000, 50_000)]  # the newest, in order
    assert inbox.dropped == 49_000 and wakes == 1


def test_a_flooded_topic_does_not_starve_the_others(graph):
    """50,000 valid then undecodable skeletons on one topic took the others from 30/s to 0 for about
    25 s. Two ros2 sources in one loop, as a session runs them: the good topic's 61 messages, sent
    among a flood of 20,000 on the other (half of them undecodable), all arrive."""
    import asyncio

    ty = M.ROS_NAMES["StampedSkeleton"]
    events = []

    async def consume(source, tag):
        async for item in source:
            events.append((tag, item.stamp))

    async def main():
        flood = L.ros2_source({"topic": "/flood/skeleton", "type": ty, "domain_id": graph.domain_id, "name": "f"})
        good = L.ros2_source({"topic": "/good/skeleton", "type": ty, "domain_id": graph.domain_id, "name": "g"})
        tasks = [asyncio.ensure_future(consume(flood, "flood")), asyncio.ensure_future(consume(good, "good"))]
        await asyncio.sleep(0.5)  # the readers exist
        pub = L.Publisher(graph)
        wf, wg = pub.writer("/flood/skeleton", ty), pub.writer("/good/skeleton", ty)
        await asyncio.get_running_loop().run_in_executor(None, _wait_matched, wf)
        await asyncio.get_running_loop().run_in_executor(None, _wait_matched, wg)
        rng = np.random.default_rng(5)

        def send():
            valid = M.encode_stamped_skeleton(1.0, "xsens", np.arange(1, 24), rng.normal(size=(23, 3)), None, 0)
            bad = bytearray(valid)  # well-formed CDR that decode_items refuses: stamped before 1970
            for at in (4, bad.index(struct.pack("<iI", 1, 0), 12)):
                bad[at : at + 8] = struct.pack("<iI", -5, 0)
            for k in range(20_000):
                wf.write(valid if k % 2 else bytes(bad))
                if k % 333 == 0:  # the good topic at its pace among the flood
                    s = hf.Skeleton(np.arange(1, 24), rng.normal(size=(23, 3)), 1767254400.0 + k, "xsens")
                    pub.write_skeleton("/good/skeleton", s)

        await asyncio.get_running_loop().run_in_executor(None, send)
        for _ in range(400):
            if sum(t == "good" for t, _ in events) >= 61:
                break
            await asyncio.sleep(0.05)
        for t in tasks:
            t.cancel()
        return events

    got = asyncio.run(asyncio.wait_for(main(), 120))
    assert sum(t == "good" for t, _ in got) == 61  # every one, though the other topic flooded
    assert 0 < sum(t == "flood" for t, _ in got) <= 10_000  # the flood's valid half, at most


@pytest.mark.parametrize("shown", [False, True])
def test_malformed_packets_from_a_peer_do_not_flood_stderr(shown):
    """A peer sending malformed RTPS made Cyclone print hundreds of raw "recv: malformed packet
    received from vendor ..." lines over the session's output. Cyclone offers no log sink, only a
    mask: its warnings are masked (HDTFUSION_DDS_WARNINGS=1 shows them, as the second case checks)."""
    code = textwrap.dedent(f"""
        import socket, struct, time
        from hdtfusion.adapters.ros2.graph import Graph
        g = Graph({_domain(22 + shown)}, "machine")
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        head = b"RTPS" + bytes([2, 1, 1, 16]) + bytes(range(12))
        bad = head + bytes([0x09, 0x01]) + struct.pack("<H", 400) + bytes(8)  # a submessage past the end
        for _ in range(100):
            for p in g.wildcard_ports():
                s.sendto(bad, ("127.0.0.1", p))
        time.sleep(1.0)
    """)
    env = {k: v for k, v in os.environ.items() if k != "HDTFUSION_DDS_WARNINGS"}
    if shown:
        env["HDTFUSION_DDS_WARNINGS"] = "1"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 0, proc.stderr
    assert ("malformed packet" in proc.stderr) == shown, proc.stderr[-500:]


def test_echo_shows_different_items_as_such_and_prints_a_message_whole_on_request():
    """``echo`` printed ``names=[16 x 'rula_grand'], values=[16 values: 3 ... 0.186762]`` for 16
    different names, with no way to print it whole."""
    from hdtfusion.adapters.ros2.tools import summary_line

    names = [f"n{k}" for k in range(16)]
    values = np.arange(16.0) / 7
    data = codec_for_indicators().encode(
        "hdtfusion_msgs/Indicators",
        {"header": {"stamp": {"sec": 5, "nanosec": 0}, "frame_id": ""}, "names": names, "values": values},
    )
    line = summary_line(M.ROS_NAMES["Indicators"], data)
    assert "16 x" not in line and "'n0', 'n1', 'n2', ... (16 items)" in line
    full = summary_line(M.ROS_NAMES["Indicators"], data, full=True).splitlines()
    assert [f"n{k}: {v:.9g}" for k, v in enumerate(values.tolist())] == full[-17:-1] and full[-1] == "---"


def codec_for_indicators():
    from hdtfusion.adapters.mcap_io.typed import codec_for

    return codec_for(M.ROS_NAMES["Indicators"])


def test_echo_gives_up_within_its_timeout():
    """``echo /nobody --timeout 3`` waited 5 s for a publisher, then 3 s more: the timeout now bounds
    the whole command."""
    proc = _cli("echo", "/nobody", "--timeout", "1", "--domain", str(_domain(24)))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "no publisher of /nobody seen within 1 s" in err, err


def test_ros2_record_waits_for_a_publisher_that_comes_later(graph, tmp_path):
    """Without --type it failed after 5 s when the topic had no publisher yet; ros2 bag record waits."""
    from hdtfusion.adapters import mcap_io

    out = tmp_path / "late.mcap"
    proc = _cli("record", "/late/skeleton", "-o", str(out), "--domain", str(graph.domain_id))
    try:
        # it says it waits, with no limit (the old 5 s one failed a publisher that came late)
        assert "waiting for a publisher" in _line_containing(proc, "waiting for a publisher", lambda: None)
        pub = L.Publisher(graph)
        skel = hf.Skeleton(np.arange(23), np.zeros((23, 3)), 1767254400.0, "xsens")
        said = _line_containing(proc, "first message in", lambda: pub.write_skeleton("/late/skeleton", skel))
        assert "/late/skeleton: recording" in said
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # a failed assertion must not leave a recorder waiting for ever
            proc.kill()
    assert proc.returncode == 0, err
    assert len(list(mcap_io.read_skeletons(out, "/late/skeleton"))) >= 1
