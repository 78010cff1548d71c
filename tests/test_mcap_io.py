"""The MCAP adapter: codecs against an independent implementation (rosbags), files, crashes, CLI."""

import math
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import hdtfusion as hf

pytest.importorskip("zstandard", reason="the [mcap] extra is not installed")
from hdtfusion.adapters import mcap_io

rosbags_typesys = pytest.importorskip("rosbags.typesys", reason="rosbags (a dev dependency) is not installed")
from hdtfusion.adapters.mcap_io import messages as M  # noqa: E402
from hdtfusion.adapters.mcap_io.cdr import Codec  # noqa: E402
from hdtfusion.adapters.mcap_io.ros2msg import parse_schema  # noqa: E402

from hdtfusion.app.align_job import align_recording  # noqa: E402
from hdtfusion.app.sim import ScenarioConfig, simulate  # noqa: E402
from hdtfusion.app.sim.record import write_session  # noqa: E402

from .helpers import rosbags_typestore  # noqa: E402

SKEL = M.ROS_NAMES["StampedSkeleton"]


@pytest.fixture(scope="module")
def typestore():
    return rosbags_typestore()


def _skeleton(rng, n=32, nan=(5, 17), stamp=1767254400.5, frame="depth_camera_link"):
    pos = rng.normal(size=(n, 3))
    pos[list(nan)] = np.nan
    return hf.Skeleton(np.arange(n), pos, stamp, frame, rng.integers(0, 4, n).astype(float), skeleton_id=2)


def test_skeleton_bytes_are_what_rosbags_reads(typestore):
    rng = np.random.default_rng(0)
    s = _skeleton(rng)
    data = M.encode_stamped_skeleton(s.stamp, s.frame_id, s.ids, s.positions, s.confidences, s.skeleton_id)
    msg = typestore.deserialize_cdr(data, SKEL)
    known = np.isfinite(s.positions).all(axis=1)
    assert msg.header.frame_id == "depth_camera_link" and msg.id == 2
    assert msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 == pytest.approx(s.stamp, abs=1e-6)
    assert [m.id for m in msg.markers] == s.ids[known].tolist()
    np.testing.assert_array_equal(
        [[m.center.pose.position.x, m.center.pose.position.y, m.center.pose.position.z] for m in msg.markers],
        s.positions[known],
    )
    np.testing.assert_array_equal([m.confidence for m in msg.markers], s.confidences[known])
    assert math.isnan(msg.markers[0].center.pose.orientation.w) and math.isnan(msg.bounding_box.height)
    # and rosbags serialises that message back to the same bytes
    assert bytes(typestore.serialize_cdr(msg, SKEL)) == data


def test_rosbags_messages_are_what_we_read(typestore):
    """Messages built and serialised by rosbags (with names, links, and a group) decode to the same values."""
    mod = typestore.types
    Time, Header = mod["builtin_interfaces/msg/Time"], mod["std_msgs/msg/Header"]
    Point, Quat = mod["geometry_msgs/msg/Point"], mod["geometry_msgs/msg/Quaternion"]
    Pose, Vec, Twist, Accel = (
        mod["geometry_msgs/msg/Pose"],
        mod["geometry_msgs/msg/Vector3"],
        mod["geometry_msgs/msg/Twist"],
        mod["geometry_msgs/msg/Accel"],
    )
    KS, Box = mod["hiros_skeleton_msgs/msg/KinematicState"], mod["hiros_skeleton_msgs/msg/Box"]
    Marker, Link = mod["hiros_skeleton_msgs/msg/Marker"], mod["hiros_skeleton_msgs/msg/Link"]
    Skel, Stamped, Group = (
        mod["hiros_skeleton_msgs/msg/Skeleton"],
        mod["hiros_skeleton_msgs/msg/StampedSkeleton"],
        mod["hiros_skeleton_msgs/msg/SkeletonGroup"],
    )
    z = Vec(x=0.0, y=0.0, z=0.0)

    def ks(x, y, zz):
        return KS(
            pose=Pose(position=Point(x=x, y=y, z=zz), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
            velocity=Twist(linear=z, angular=z),
            acceleration=Accel(linear=z, angular=z),
        )

    markers = [
        Marker(id=i, name=name, confidence=0.5 + i, center=ks(i * 0.1, -i * 0.2, 1.0))
        for i, name in enumerate(["PELVIS", "SPINE_NAVEL", "", "NECK_LONGER_NAME"])
    ]
    links = [Link(id=0, name="pelvis-spine", parent_marker=0, child_marker=1, confidence=1.0, center=ks(0, 0, 0))]
    box = Box(center=ks(0, 0, 0), height=1.0, length=2.0, width=3.0)
    stamp = Time(sec=100, nanosec=250_000_000)
    msg = Stamped(
        header=Header(stamp=stamp, frame_id="cam"),
        id=7,
        src_time=stamp,
        src_frame="cam",
        max_markers=32,
        max_links=1,
        confidence=0.9,
        bounding_box=box,
        markers=markers,
        links=links,
    )
    data = bytes(typestore.serialize_cdr(msg, SKEL))
    codec = Codec(parse_schema(SKEL, M.schema_for(SKEL)))
    (s,) = mcap_io.reader.skeletons_from("hiros_skeleton_msgs/StampedSkeleton", codec, data)
    assert s.ids.tolist() == [0, 1, 2, 3] and s.skeleton_id == 7 and s.frame_id == "cam" and s.stamp == 100.25
    np.testing.assert_allclose(s.positions[:, 1], [0.0, -0.2, -0.4, -0.6])
    np.testing.assert_allclose(s.confidences, [0.5, 1.5, 2.5, 3.5])
    # names of one length take the vectorised path; the generic path gives the same
    same_names = Stamped(
        header=msg.header,
        id=7,
        src_time=stamp,
        src_frame="cam",
        max_markers=32,
        max_links=0,
        confidence=0.9,
        bounding_box=box,
        markers=[Marker(id=i, name="JNT", confidence=1.0, center=ks(i, i, i)) for i in range(5)],
        links=links,
    )
    d2 = bytes(typestore.serialize_cdr(same_names, SKEL))
    fast = M.decode_stamped_skeleton_fast(d2)
    assert fast is not None and fast[0][3].tolist() == [0, 1, 2, 3, 4]
    np.testing.assert_array_equal(fast[0][4][:, 2], np.arange(5.0))
    grp = Group(
        header=Header(stamp=stamp, frame_id="world"),
        skeletons=[
            Skel(
                id=k,
                src_time=Time(sec=100 + k, nanosec=0),
                src_frame=f"cam{k}",
                max_markers=32,
                max_links=0,
                confidence=1.0,
                bounding_box=box,
                markers=markers[: k + 1],
                links=[],
            )
            for k in range(3)
        ],
    )
    gname = M.ROS_NAMES["SkeletonGroup"]
    gcodec = Codec(parse_schema(gname, M.schema_for(gname)))
    skels = mcap_io.reader.skeletons_from(
        "hiros_skeleton_msgs/SkeletonGroup", gcodec, bytes(typestore.serialize_cdr(grp, gname))
    )
    assert [s.skeleton_id for s in skels] == [0, 1, 2] and [len(s) for s in skels] == [1, 2, 3]
    assert [s.frame_id for s in skels] == ["cam0", "cam1", "cam2"] and skels[2].stamp == 102.0


@pytest.mark.parametrize("ros_type", ["TFMessage", "AlignmentStep", "MarkerArray", "SignalChunk", "Indicators"])
def test_generic_codec_matches_rosbags(typestore, ros_type):
    name = M.ROS_NAMES[ros_type]
    codec = Codec(parse_schema(name, M.schema_for(name)))
    plain = name.replace("/msg/", "/")
    rng = np.random.default_rng(1)
    value = {
        "TFMessage": lambda: {
            "transforms": [
                {
                    "header": {"stamp": {"sec": 5, "nanosec": 7}, "frame_id": "world"},
                    "child_frame_id": "xsens",
                    "transform": {
                        "translation": {"x": 1.0, "y": 2.0, "z": 3.0},
                        "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                    },
                }
            ]
        },
        "AlignmentStep": lambda: {
            "header": {"frame_id": "camera"},
            "aligned": True,
            "skipped": "",
            "rms": 0.03,
            "n_rotation_pairs": 13,
            "n_clusters": 2,
            "flipped": False,
            "skew": 0.004,
        },
        "MarkerArray": lambda: {
            "markers": [
                {
                    "header": {"frame_id": "world"},
                    "ns": "aligned",
                    "id": 0,
                    "type": 7,
                    "points": rng.normal(size=(23, 3)),
                    "scale": {"x": 0.05},
                }
            ]
        },
        "SignalChunk": lambda: {
            "sensor": "polar_h10_ecg",
            "unit": "uV",
            "sample_rate": 130.0,
            "channels": 1,
            "stamps": np.arange(73) / 130.0,
            "values": rng.normal(size=73),
            "sensor_stamps_ns": np.arange(73, dtype=np.int64),
            "gaps": 0,
        },
        "Indicators": lambda: {
            "header": {"stamp": {"sec": 3, "nanosec": 5}, "frame_id": ""},
            "source": "xsens",
            "names": ["rula_grand", "trunk_flexion"],
            "values": np.array([4.0, 31.5]),
        },
    }[ros_type]()
    data = codec.encode(plain, value)
    theirs = typestore.deserialize_cdr(data, name)
    assert bytes(typestore.serialize_cdr(theirs, name)) == data
    back = codec.decode(plain, data)
    if ros_type == "MarkerArray":
        pts = theirs.markers[0].points
        np.testing.assert_array_equal([[p.x, p.y, p.z] for p in pts], value["markers"][0]["points"])
        assert back["markers"][0]["ns"] == "aligned"
    elif ros_type == "SignalChunk":
        np.testing.assert_array_equal(theirs.values, value["values"])
        np.testing.assert_array_equal(back["values"], value["values"])
    elif ros_type == "Indicators":
        assert list(theirs.names) == ["rula_grand", "trunk_flexion"] and list(back["names"]) == list(theirs.names)
        np.testing.assert_array_equal(theirs.values, [4.0, 31.5])


def test_indicators_are_read_back_as_columns(tmp_path):
    path = tmp_path / "ind.mcap"
    with mcap_io.Recorder(path) as rec:
        rec.write_indicators("/hdtfusion/ergonomics", 100.0, ["rula_grand", "trunk_flexion"], [3, 20.5])
        rec.write_indicators("/hdtfusion/ergonomics", 101.0, ["rula_grand", "reba_final"], [5, 7])
        with pytest.raises(hf.InputError, match="one value per name"):
            rec.write_indicators("/hdtfusion/ergonomics", 102.0, ["a"], [1, 2])
    cols = mcap_io.read_indicators(path, "/hdtfusion/ergonomics")
    assert cols["stamp"].tolist() == [100.0, 101.0] and cols["rula_grand"].tolist() == [3.0, 5.0]
    assert cols["trunk_flexion"][0] == 20.5 and np.isnan(cols["trunk_flexion"][1]) and np.isnan(cols["reba_final"][0])
    with pytest.raises(mcap_io.RecordingError, match="no topic"):
        mcap_io.read_indicators(path, "/nope")


def test_record_and_read_back(tmp_path):
    rng = np.random.default_rng(2)
    path = tmp_path / "r.mcap"
    skels = [_skeleton(rng, stamp=1767254400.0 + k / 30) for k in range(50)]
    T = hf.Transform.from_quaternion([0, 0, 0.6, 0.8], [1, 2, 3])
    with mcap_io.Recorder(path) as rec:
        rec.write_transforms([("world", "depth_camera_link", T)], skels[0].stamp, static=True)
        for s in skels:
            rec.write_skeleton("/k/skel", s)
            rec.write_skeleton_markers("/k/markers", s, hf.joints.KINECT_BONES, ns="k")
    infos = {t.topic: t for t in mcap_io.topics(path)}
    assert infos["/k/skel"].count == 50 and infos["/k/skel"].type == SKEL
    assert infos["/k/skel"].start == pytest.approx(skels[0].stamp) and infos["/k/markers"].understood == "skeleton"
    back = list(mcap_io.read_skeletons(path, "/k/skel"))
    assert len(back) == 50
    for a, b in zip(skels, back):
        known = np.isfinite(a.positions).all(axis=1)
        np.testing.assert_array_equal(b.ids, a.ids[known])
        np.testing.assert_array_equal(b.positions, a.positions[known])
        assert b.stamp == pytest.approx(a.stamp, abs=1e-6) and b.frame_id == a.frame_id
    tree = mcap_io.read_frame_tree(path)
    assert tree.lookup("world", "depth_camera_link").allclose(T, atol=1e-12)


def test_files_we_write_open_in_rosbags(tmp_path, typestore):
    """rosbags' own MCAP storage reads the file as a rosbag2 bag (with the metadata it writes)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    rng = np.random.default_rng(3)
    bag = tmp_path / "bag"
    skel = _skeleton(rng)
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/k/skel", SKEL, typestore=typestore)
        data = M.encode_stamped_skeleton(skel.stamp, skel.frame_id, skel.ids, skel.positions, skel.confidences)
        w.write(conn, int(skel.stamp * 1e9), data)
    mcap_file = next(bag.glob("*.mcap"))
    (back,) = list(mcap_io.read_skeletons(mcap_file, "/k/skel"))
    np.testing.assert_array_equal(back.positions, skel.positions[np.isfinite(skel.positions).all(axis=1)])
    assert back.system is None  # a foreign file's channel does not say: left to hdtfusion.joints.system_of
    with Reader(bag) as r:
        ((conn, ts, raw),) = list(r.messages())
        assert typestore.deserialize_cdr(raw, conn.msgtype).id == 0


def test_azure_kinect_marker_array(tmp_path):
    """The Azure Kinect ROS driver's body tracking: marker id = body * 100 + joint, one skeleton per body."""
    path = tmp_path / "k4a.mcap"
    name = M.ROS_NAMES["MarkerArray"]
    rng = np.random.default_rng(4)
    bodies = {1: rng.normal(size=(32, 3)), 3: rng.normal(size=(32, 3))}
    with mcap_io.Recorder(path) as rec:
        markers = [
            {
                "header": {"stamp": {"sec": 10, "nanosec": 0}, "frame_id": "depth_camera_link"},
                "ns": "",
                "id": b * 100 + j,
                "type": 2,
                "action": 0,
                "pose": {"position": dict(zip("xyz", pos[j])), "orientation": {"w": 1.0}},
            }
            for b, pos in bodies.items()
            for j in range(32)
        ]
        rec.write_message("/body_tracking_data", name, {"markers": markers}, 10.0)
    skels = list(mcap_io.read_skeletons(path, "/body_tracking_data"))
    assert [s.skeleton_id for s in skels] == [1, 3]
    for s in skels:
        assert s.ids.tolist() == list(range(32)) and s.frame_id == "depth_camera_link" and s.stamp == 10.0
        assert s.system == "kinect"  # the driver's layout says it
        np.testing.assert_array_equal(s.positions, bodies[s.skeleton_id])
    assert [s.skeleton_id for s in mcap_io.read_skeletons(path, "/body_tracking_data", skeleton_id=3)] == [3]


def test_schema_with_pkg_msg_spellings_is_accepted(tmp_path):
    """Bags in the wild mix pkg/msg/Type and pkg/Type; a section defined as MSG: pkg/msg/Type resolves."""
    text = M.schema_for(SKEL).decode().replace("MSG: hiros_skeleton_msgs/Marker", "MSG: hiros_skeleton_msgs/msg/Marker")
    text = text.replace("hiros_skeleton_msgs/Marker[] markers", "Marker[] markers")  # a bare, same-package name
    path = tmp_path / "s.mcap"
    rng = np.random.default_rng(5)
    s = _skeleton(rng)
    with mcap_io.Recorder(path) as rec:
        data = M.encode_stamped_skeleton(s.stamp, s.frame_id, s.ids, s.positions, s.confidences)
        rec.write("/s", "hiros_skeleton_msgs/StampedSkeleton", data, s.stamp, schema=text.encode())
    (back,) = list(mcap_io.read_skeletons(path, "/s"))
    assert len(back) == 30


def test_bad_input_gives_clear_errors(tmp_path):
    path = tmp_path / "x.mcap"
    rng = np.random.default_rng(6)
    with mcap_io.Recorder(path) as rec:
        s = _skeleton(rng)
        rec.write_skeleton("/s", s)
        good = M.encode_stamped_skeleton(s.stamp, s.frame_id, s.ids, s.positions, s.confidences)
        rec.write("/s", SKEL, good[:200], s.stamp + 1)  # bytes that do not match the schema
        rec.write("/unknown", "some_pkg/msg/Thing", b"\x00\x01\x00\x00abcd", s.stamp, schema=b"int32 a\n")
        rec.write_transforms([("a", "b", hf.Transform.identity())], s.stamp)
    with pytest.raises(mcap_io.RecordingError, match=r"no topic '/nope'.*'/s'"):
        list(mcap_io.read_skeletons(path, "/nope"))
    with pytest.raises(mcap_io.RecordingError, match="not a skeleton type"):
        list(mcap_io.read_skeletons(path, "/unknown"))
    with pytest.warns(RuntimeWarning, match=r"skipped a message.*hex|skipped a message"):
        back = list(mcap_io.read_skeletons(path, "/s"))
    assert len(back) == 1
    assert {t.topic: t.understood for t in mcap_io.topics(path)}["/unknown"] is None
    with pytest.raises(hf.InputError, match="No such recording"):
        mcap_io.topics(tmp_path / "missing.mcap")


def test_truncated_file_is_read_up_to_the_last_complete_chunk(tmp_path):
    path = tmp_path / "t.mcap"
    rng = np.random.default_rng(7)
    with mcap_io.Recorder(path, chunk_size=4096) as rec:
        for k in range(300):
            rec.write_skeleton("/s", _skeleton(rng, stamp=1000.0 + k))
    raw = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.warns(RuntimeWarning, match="truncated or damaged"):
        back = list(mcap_io.read_skeletons(cut, "/s"))
    assert 50 < len(back) < 300
    assert [s.stamp for s in back] == [1000.0 + k for k in range(len(back))]


WRITER = textwrap.dedent("""
    import sys, time, numpy as np, hdtfusion as hf
    from hdtfusion.adapters import mcap_io
    rng = np.random.default_rng(0)
    with mcap_io.Recorder(sys.argv[1], flush_interval=0.05) as rec:
        k = 0
        while True:
            rec.write_skeleton("/s", hf.Skeleton(np.arange(23), rng.normal(size=(23, 3)), 1000.0 + k * 0.01))
            k += 1
            if k == 200:
                print("ready", flush=True)
            if sys.argv[2] == "interrupt" and k == 400:
                raise KeyboardInterrupt
            time.sleep(0.0005)
""")


@pytest.mark.parametrize("how", ["sigkill", "interrupt", "sigterm"])
def test_recording_survives_kill_and_ctrl_c(tmp_path, how):
    path = tmp_path / f"{how}.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path), how], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "ready"
    if how == "sigkill":
        time.sleep(0.3)
        proc.send_signal(signal.SIGKILL)
    elif how == "sigterm":
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=20)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        back = list(mcap_io.read_skeletons(path, "/s"))
    assert len(back) >= 200
    truncated = any("truncated" in str(w.message) for w in caught)
    assert truncated == (how == "sigkill")  # a clean close leaves no warning
    if how == "interrupt":
        assert len(back) == 400


def test_align_command_end_to_end(tmp_path, capsys):
    from hdtfusion.app.cli import main

    session = simulate(ScenarioConfig(duration_s=40.0, seed=2, outage_s=0))
    src, out = tmp_path / "in.mcap", tmp_path / "out.mcap"
    write_session(src, session, progress=False)
    assert main(["info", str(src)]) == 0
    assert "/xsens/skeleton" in capsys.readouterr().out
    assert main(["align", str(src), "-o", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "final T_world_xsens" in text
    infos = {t.topic: t for t in mcap_io.topics(out)}
    for topic in (
        "/xsens/skeleton",
        "/markerless/skeleton",
        "/tf",
        "/tf_static",
        "/hdtfusion/aligned_skeleton",
        "/hdtfusion/alignment",
        "/hdtfusion/aligned_markers",
    ):
        assert infos[topic].count > 0, topic
    # the aligned skeleton is where the truth is: compare its pelvis with the simulated world pelvis
    aligned = list(mcap_io.read_skeletons(out, "/hdtfusion/aligned_skeleton"))
    assert aligned[0].frame_id == "world"
    k = np.searchsorted(session.inertial_stamps, [s.stamp for s in aligned])
    err = np.linalg.norm(np.stack([s.positions[0] for s in aligned]) - session.truth_inertial_world[k, 0], axis=1)
    assert np.median(err) < 0.05
    # streaming gives the same steps as the whole recording at once (the default), step by step
    out2 = tmp_path / "out2.mcap"
    s1 = align_recording(src, out, progress=False)
    s2 = align_recording(src, out2, progress=False, batch=False)
    assert s1.final_transform.allclose(s2.final_transform, atol=1e-9)
    assert s1.skipped == s2.skipped and s1.steps == s2.steps
    tf1, tf2 = list(mcap_io.iter_transforms(out, ("/tf",))), list(mcap_io.iter_transforms(out2, ("/tf",)))
    assert len(tf1) == len(tf2) > 100
    for a, b in zip(tf1, tf2):
        assert a[:3] == b[:3] and a[3].allclose(b[3], atol=1e-9)


def test_ambiguous_topics_are_listed(tmp_path):
    path = tmp_path / "two.mcap"
    rng = np.random.default_rng(8)
    with mcap_io.Recorder(path) as rec:
        for topic in ("/a", "/b"):
            rec.write_skeleton(topic, _skeleton(rng))
        rec.write_skeleton("/x", hf.Skeleton(np.arange(1, 24), rng.normal(size=(23, 3)), 1.0, "xsens"))
    with pytest.raises(mcap_io.RecordingError, match=r"markerless candidates \['/a', '/b'\]"):
        mcap_io.guess_skeleton_topics(path)
    assert mcap_io.guess_skeleton_topics(path, reference="/b") == ("/b", "/x")


def test_time_span_from_the_summary_equals_the_scan_of_every_message(tmp_path):
    path = tmp_path / "span.mcap"
    rng = np.random.default_rng(9)
    with mcap_io.Recorder(path) as rec:
        for k, topic in enumerate(("/b", "/a", "/b", "/a")):  # not in time order across topics
            rec.write_skeleton(topic, _skeleton(rng, stamp=1767254400.25 + (3 - k) * 7.5))
    infos = mcap_io.topics(path)
    scanned = (min(t.start for t in infos), max(t.end for t in infos))
    # 1 µs: Unix seconds as floats resolve 0.24 µs
    assert mcap_io.time_span(path) == pytest.approx(scanned, abs=1e-6)
    assert mcap_io.time_span(path) == pytest.approx((1767254400.25, 1767254422.75), abs=1e-6)
    cut = tmp_path / "cut.mcap"  # no summary: the messages are scanned
    cut.write_bytes(path.read_bytes()[: path.stat().st_size - 200])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert mcap_io.time_span(cut) == pytest.approx(scanned, abs=1e-6)
    empty = tmp_path / "empty.mcap"
    with mcap_io.Recorder(empty):
        pass
    assert mcap_io.time_span(empty) is None


def test_demo_writes_an_mcap(tmp_path):
    from hdtfusion.app.cli import main

    rec = tmp_path / "demo.mcap"
    assert (
        main(["demo", "--duration", "30", "--out", str(tmp_path / "d"), "--no-plots", "--json", "--mcap", str(rec)])
        == 0
    )
    names = {t.topic for t in mcap_io.topics(rec)}
    assert {"/markerless/skeleton", "/xsens/skeleton", "/tf_static"} <= names


def test_fast_encoders_equal_the_generic_codec(typestore):
    """The hand-written encoders (TF, alignment step, markers) give the bytes the schema-driven codec
    gives, which rosbags reads (tests above)."""
    rng = np.random.default_rng(9)
    cases = [
        ("TFMessage", M.encode_tf_message(5.5, [("world", "xsens", (1.0, 2.0, 3.0), (0.0, 0.0, 0.6, 0.8))])),
        (
            "AlignmentStep",
            M.encode_alignment_step(
                7.25, "cam", None, 0.031, 13, 2, False, 0.004, (0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0), (math.nan,) * 7
            ),
        ),
        (
            "MarkerArray",
            M.encode_marker_array(
                [(3.0, "world", "a", 0, 7, (0.05, 0.05, 0.05), (1, 0, 0, 1), 0.25, rng.normal(size=(23, 3)))]
            ),
        ),
    ]
    for kind, data in cases:
        name = M.ROS_NAMES[kind]
        codec = Codec(parse_schema(name, M.schema_for(name)))
        plain = name.replace("/msg/", "/")
        assert codec.encode(plain, codec.decode(plain, data)) == data, kind
        assert bytes(typestore.serialize_cdr(typestore.deserialize_cdr(data, name), name)) == data, kind


def test_template_encoder_gives_the_same_bytes():
    rng = np.random.default_rng(10)
    enc = M.SkeletonEncoder()
    for trial in range(120):
        n = int(rng.integers(1, 40))
        ids = np.arange(n) + int(rng.integers(0, 3))
        pos = rng.normal(size=(n, 3))
        pos[rng.uniform(size=n) < 0.2] = np.nan
        if trial % 17 == 0:
            pos[:] = np.nan
        conf = rng.integers(0, 4, n).astype(float) if trial % 2 else None
        frame = ["cam", "depth_camera_link", "x", "world_frame"][trial % 4]
        stamp = 1767254400 + float(rng.uniform(0, 1e4))
        expected = M.encode_stamped_skeleton(stamp, frame, ids, pos, conf, trial % 3)
        assert enc.encode(stamp, frame, ids, pos, conf, trial % 3) == expected, trial


def test_a_crafted_marker_count_is_refused_before_anything_is_allocated():
    import struct
    import tracemalloc

    ids = np.array([1234567, 1234568, 1234569])
    data = bytearray(M.encode_stamped_skeleton(1.0, "cam", ids, np.ones((3, 3)), None, 0))
    at = data.find(struct.pack("<Ii", 3, 1234567))
    data[at : at + 4] = struct.pack("<I", 100_000_000)
    tracemalloc.start()
    with pytest.raises(hf.ProtocolError, match="cannot fit"):
        M.decode_stamped_skeleton_fast(bytes(data))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 1_000_000  # nothing of the claimed 100 million markers was allocated
    assert all(key[1] <= M._MAX_CACHED_MARKERS for key in M._LAYOUTS)


def test_a_bvh_that_declares_millions_of_frames_without_channels_is_refused(tmp_path):
    from hdtfusion.adapters import xsens

    p = tmp_path / "x.bvh"
    p.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n}\nMOTION\nFrames: 5000000\nFrame Time: 0.01\n")
    with pytest.raises(hf.ProtocolError, match="channels"):
        xsens.read_bvh(p)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 3),  # which of four joint sets (a layout each)
            st.sampled_from(["xsens", "cam", "a_much_longer_frame_name"]),
            st.booleans(),  # a confidence or none
        ),
        min_size=1,
        max_size=40,
    ),
    st.integers(0, 2**31 - 1),
    st.booleans(),
)
def test_the_columnar_series_equals_the_per_message_skeletons(tmp_path_factory, frames, seed, shuffled):
    """Messages of random layouts (joint sets, frame ids, with and without confidences) in one topic,
    their stamps in order or not: read_skeleton_series gives what read_skeletons gives, joint by
    joint, stamp by stamp."""
    rng = np.random.default_rng(seed)
    sets = [np.arange(1, 24), np.arange(1, 12), np.array([1, 5, 9, 23]), np.arange(2, 24, 2)]
    path = tmp_path_factory.mktemp("series") / "s.mcap"
    with mcap_io.Recorder(path) as rec:
        for k, (which, frame, conf) in enumerate(frames):
            ids = sets[which]
            pos = rng.normal(size=(ids.size, 3))
            c = rng.uniform(0, 3, ids.size) if conf else None
            stamp = 100.0 + 0.01 * (rng.permutation(len(frames))[k] if shuffled else k)
            rec.write_skeleton("/s", hf.Skeleton(ids, pos, stamp, frame, c, system="xsens"))
    series = mcap_io.read_skeleton_series(path, "/s")
    in_file = list(mcap_io.read_skeletons(path, "/s"))
    skels = sorted(in_file, key=lambda s: s.stamp)
    assert len(series) == len(skels)
    # the system the skeletons said travels in the channel's metadata, to both readers
    assert series.system == "xsens" and {s.system for s in skels} == {"xsens"}
    np.testing.assert_array_equal(series.stamps, [s.stamp for s in skels])
    assert series.frame_id == in_file[0].frame_id  # the first message's
    for k, s in enumerate(skels):
        np.testing.assert_array_equal(series.positions[k][np.searchsorted(series.ids, s.ids)], s.positions)
        missing = np.setdiff1d(series.ids, s.ids)
        assert np.isnan(series.positions[k][np.searchsorted(series.ids, missing)]).all()
        if s.confidences is not None:
            np.testing.assert_array_equal(series.confidence[k][np.searchsorted(series.ids, s.ids)], s.confidences)
        back = series.skeleton(k)
        np.testing.assert_array_equal(back.ids, s.ids)


_SIGNAL_KINDS = [  # sensor, unit, frame id: one layout each (with the sample counts)
    ("polar_h10_ecg", "µV", ""),
    ("plux_eda", "uS", "plux"),
    ("plux_ed2", "uS", "plux"),  # the length of the one before: another sensor in the same bytes
    ("", "", "a_longer_frame_id"),
]


def _signal_message(codec, rng, kind: int, n: int, ch: int, sensor_ns: bool, bad: str) -> bytes:
    sensor, unit, frame = _SIGNAL_KINDS[kind]
    values = rng.normal(size=n * ch)
    stamp = {"sec": int(rng.integers(0, 2**31)), "nanosec": int(rng.integers(0, 10**9))}
    value = {
        "header": {"stamp": stamp, "frame_id": frame},
        "sensor": sensor,
        "unit": unit,
        "sample_rate": float(rng.choice([0.0, 130.0, 1000.0])),
        "channels": ch + (1 if bad == "channels" else 0),
        "stamps": 1767254400.0 + np.cumsum(rng.random(n)),
        "values": values,
        "sensor_stamps_ns": rng.integers(-(2**62), 2**62, n) if sensor_ns else np.zeros(0, np.int64),
        "gaps": int(rng.integers(0, 2**32)),
    }
    data = codec.encode("hdtfusion_msgs/SignalChunk", value)
    return data[: len(data) // 2] if bad == "cut" else data


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, len(_SIGNAL_KINDS) - 1),
            st.sampled_from([0, 1, 7, 73]),  # samples
            st.integers(1, 3),  # channels
            st.booleans(),  # the sensor's own stamps, or none
            st.sampled_from(["", "", "", "cut", "channels"]),  # well formed, cut short, counts that disagree
            st.integers(1, 6),  # messages of this layout in a row
        ),
        min_size=1,
        max_size=12,
    ),
    st.integers(0, 2**31 - 1),
)
# messages of one byte length and another structure: another sensor name of the same length; one
# sample of two channels with the sensor's stamps beside two samples of one channel without
@example([(1, 7, 1, False, "", 3), (2, 7, 1, False, "", 3)], 0)
@example([(0, 1, 2, True, "", 2), (0, 2, 1, False, "", 2)], 1)
def test_signal_chunks_decoded_in_batches_are_what_signal_from_gives_each(runs, seed):
    """Runs of SignalChunk messages of random layouts (sensor and unit, frame id, samples, channels,
    the sensor's stamps or none), some cut short or with counts that disagree: the batches give
    each message's chunk as signal_from does, field for field and type for type, and skip the same
    messages."""
    from unittest import mock

    from hdtfusion.adapters.mcap_io import signal_batch
    from hdtfusion.adapters.mcap_io.reader import signal_from

    name = "hdtfusion_msgs/SignalChunk"
    codec = Codec(parse_schema("hdtfusion_msgs/msg/SignalChunk", M.schema_for(M.ROS_NAMES["SignalChunk"])))
    rng = np.random.default_rng(seed)
    datas = [_signal_message(codec, rng, k, n, c, x, bad) for k, n, c, x, bad, reps in runs for _ in range(reps)]
    want, skipped = [], 0
    for d in datas:
        try:
            want.append(signal_from(name, codec, d))
        except hf.ProtocolError:
            skipped += 1
    builder = signal_batch.SignalBuilder("/s")
    # every run batched, however short (the builder decodes runs under SHORT one by one)
    with warnings.catch_warnings(), mock.patch.object(signal_batch, "SHORT", 1):
        warnings.simplefilter("ignore")  # the skipped messages' warnings
        for k, d in enumerate(datas):
            builder.add(name, codec, d, k)
        got = builder.close()
    assert builder.skipped == skipped and len(got) == len(want)
    for a, b in zip(got, want):
        assert a.keys() == b.keys()
        for key, v in b.items():
            if isinstance(v, np.ndarray):
                assert a[key].dtype == v.dtype and a[key].shape == v.shape, key
                np.testing.assert_array_equal(a[key], v)
            else:
                assert type(a[key]) is type(v) and a[key] == v, key


def test_read_streams_gives_the_signal_chunks_read_signals_gives(tmp_path):
    path = tmp_path / "sig.mcap"
    rng = np.random.default_rng(3)
    with mcap_io.Recorder(path) as rec:
        for k in range(30):  # two topics interleaved, one of two sample counts
            n = 100 if k % 7 else 37
            rec.write_signal("/eda", sensor="plux_eda", unit="uS", sample_rate=1000.0,
                             stamps=k + np.arange(n) / 1000, values=rng.random(n))  # fmt: skip
            rec.write_signal("/ecg", sensor="polar_h10_ecg", unit="uV", sample_rate=130.0,
                             stamps=k + np.arange(73) / 130, values=rng.normal(size=(73, 2)),
                             sensor_stamps_ns=np.arange(73) * 7_692_307)  # fmt: skip
    got = mcap_io.read_streams(path, signals=["/eda", "/ecg"]).signals
    for topic in ("/eda", "/ecg"):
        want = list(mcap_io.read_signals(path, topic))
        assert len(got[topic]) == len(want) == 30
        for a, b in zip(got[topic], want):
            assert a["sensor"] == b["sensor"] and a["gaps"] == b["gaps"]
            for key in ("stamps", "values", "sensor_stamps_ns"):
                np.testing.assert_array_equal(a[key], b[key])


def test_only_hdtfusions_signal_schema_is_decoded_in_batches():
    from hdtfusion.adapters.mcap_io.signal_batch import standard_signal_layout

    text = M.schema_for(M.ROS_NAMES["SignalChunk"])
    assert standard_signal_layout(Codec(parse_schema("hdtfusion_msgs/msg/SignalChunk", text)))
    other = text.replace(b"uint32 gaps", b"uint32 gaps\nfloat64 offset")
    assert other != text and not standard_signal_layout(Codec(parse_schema("hdtfusion_msgs/msg/SignalChunk", other)))


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 40),
    st.integers(1, 32),
    st.floats(0.0, 0.6),
    st.booleans(),
    st.sampled_from(["world", "depth_camera_link", ""]),
    st.integers(0, 2**31 - 1),
)
def test_skeletons_encoded_together_are_the_bytes_of_each_encoded_alone(T, J, missing, with_conf, frame, seed):
    """``SkeletonEncoder.encode_many`` (the aligned skeleton of ``align``, written in columns) gives,
    row for row, the bytes of ``encode``: any count of frames and joints, any joints missing (rows
    of the same layout written together), with or without confidences, stamps that round to the
    nanosecond either way."""
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(T, J, 3))
    pos[rng.random((T, J)) < missing] = np.nan
    conf = rng.random((T, J)) if with_conf else None
    stamps = 1767254400.0 + np.cumsum(rng.random(T) / 30) + rng.integers(0, 2, T) * 0.4999999995e-9
    ids = np.sort(rng.choice(100, J, replace=False))
    enc = M.SkeletonEncoder()
    enc.BLOCK = 7  # blocks end inside runs of one layout too
    many = enc.encode_many(stamps, frame, ids, pos, conf)
    for k in range(T):
        c = None if conf is None else conf[k]
        assert many[k] == M.SkeletonEncoder().encode(float(stamps[k]), frame, ids, pos[k], c), k


def test_a_skeleton_topic_says_its_joint_system_in_the_channel_metadata(tmp_path):
    """What a skeleton says of its system is written once, to its topic's channel (``joint_system``),
    and read back by every skeleton reader; a name the reader does not know is left to the guess."""
    from mcap.reader import make_reader

    path = tmp_path / "s.mcap"
    with mcap_io.Recorder(path) as rec:
        rec.write_skeleton("/xs", hf.Skeleton(np.arange(1, 6), np.zeros((5, 3)), 1.0, "xsens", system="xsens"))
        rec.write_skeleton("/k", hf.Skeleton(np.arange(1, 6), np.zeros((5, 3)), 1.0, "cam", system="kinect"))
        rec.write_skeleton("/unsaid", hf.Skeleton(np.arange(0, 5), np.zeros((5, 3)), 1.0, "cam"))
    with open(path, "rb") as f:
        channels = {c.topic: c.metadata for c in make_reader(f).get_summary().channels.values()}
    assert channels == {"/xs": {"joint_system": "xsens"}, "/k": {"joint_system": "kinect"}, "/unsaid": {}}
    assert next(mcap_io.read_skeletons(path, "/k")).system == "kinect"  # ids 1..5 alone would say xsens
    assert mcap_io.read_skeleton_series(path, "/k").system == "kinect"
    assert next(mcap_io.read_skeletons(path, "/unsaid")).system is None
    assert mcap_io.read_skeleton_series(path, "/unsaid").system == "kinect"  # guessed: it holds joint 0


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 30), st.integers(0, 2**31 - 1))
def test_alignment_steps_and_tf_encoded_in_columns_are_each_message_alone(n, seed):
    """``encode_alignment_steps`` (the ``align`` job's steps, those of one skip reason encoded
    together) gives, row for row and in order, the message of each step encoded alone, and the
    codec reads each one back; ``encode_tf_messages`` likewise."""
    rng = np.random.default_rng(seed)
    reasons = [None, "mirrored reference skeleton", "no moving skeleton within max_skew"]
    skipped = [reasons[k] for k in rng.integers(0, 3, n)]
    stamps = rng.uniform(0, 2e9, n)
    cols = (rng.normal(size=n), rng.integers(0, 20, n), rng.integers(0, 9, n), rng.integers(0, 2, n).astype(bool))
    skew, ftq, tq = rng.normal(size=n), rng.normal(size=(n, 7)), rng.normal(size=(n, 7))
    ftq[rng.uniform(size=n) < 0.3] = np.nan
    many = M.encode_alignment_steps(stamps, "world", skipped, *cols, skew, ftq, tq)
    codec = mcap_io.typed.codec_for(M.ROS_NAMES["AlignmentStep"])
    for i, data in enumerate(many):
        one = [stamps[i], "world", skipped[i], *(c[i].item() for c in cols), skew[i], tuple(ftq[i]), tuple(tq[i])]
        assert data == M.encode_alignment_step(*one)
        back = codec.decode("hdtfusion_msgs/AlignmentStep", data)
        assert back["skipped"] == (skipped[i] or "") and back["n_rotation_pairs"] == cols[1][i]
    values = rng.normal(size=(n, 2, 7))
    tfs = M.encode_tf_messages(stamps, (("world", "camera"), ("camera", "xsens")), values)
    for i, data in enumerate(tfs):
        items = [
            (p, c, tuple(values[i, k, :3]), tuple(values[i, k, 3:]))
            for k, (p, c) in enumerate([("world", "camera"), ("camera", "xsens")])
        ]
        assert data == M.encode_tf_message(stamps[i], items)
        assert M.tf_frames(data) == [("world", "camera"), ("camera", "xsens")]


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 40), st.floats(0.0, 0.5), st.integers(0, 2**31 - 1))
def test_skeleton_markers_written_in_columns_are_each_frames_alone(T, missing, seed):
    """``write_skeletons_markers`` (the ``align`` job's 10 Hz markers; frames that know the same
    joints encoded together) writes, frame for frame and in order, the MarkerArray that
    ``write_skeleton_markers`` writes of that frame alone: every known joint a point, every bone
    between two known joints a line."""

    class Capture(mcap_io.typed.MessageWriter):
        def __init__(self):
            super().__init__()
            self.out = []

        def write(self, topic, ros_type, data, log_time):
            self.out.append((topic, data, log_time))

    rng = np.random.default_rng(seed)
    ids = np.arange(1, 24)
    pos = rng.normal(size=(T, 23, 3))
    pos[rng.uniform(size=(T, 23)) < missing] = np.nan
    stamps = 1767254400.0 + np.arange(T) / 10
    many, alone = Capture(), Capture()
    many.write_skeletons_markers("/m", stamps, "world", ids, pos, hf.joints.XSENS_BONES, ns="a", color=(1, 0, 0, 1))
    for k in range(T):
        known = np.isfinite(pos[k]).all(axis=1)
        skel = hf.Skeleton(ids[known], pos[k][known], float(stamps[k]), "world")
        alone.write_skeleton_markers("/m", skel, hf.joints.XSENS_BONES, ns="a", color=(1, 0, 0, 1))
    assert many.out == alone.out


@pytest.mark.parametrize("window", [1_000, 4_321])
def test_align_in_windows_writes_the_messages_of_one_window(tmp_path, monkeypatch, window):
    """The batch path aligns a window of messages at a time (its memory is a window's): the output,
    topic by topic and message by message, is what the recording aligned in one window gives: the
    same bytes, or where a fitted number differs in its last bits, the same message decoded, to
    1e-12. (The windows' inputs are equal; the last window's fits, a batch of another size, came
    out apart in their last bits on 21 of 2,661 steps here.)"""
    from hdtfusion.adapters.mcap_io import iter_raw
    from hdtfusion.adapters.mcap_io.reader import Decoders

    from hdtfusion.app.align_job import _AlignJob, align_recording
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session

    src = tmp_path / "s.mcap"
    write_session(src, simulate(ScenarioConfig(duration_s=90.0, seed=6, outage_s=10.0)), progress=False)
    outs = {}
    for name, size in (("one", 10**9), ("windows", window)):
        monkeypatch.setattr(_AlignJob, "WINDOW_MESSAGES", size)
        outs[name] = tmp_path / f"{name}.mcap"
        align_recording(src, outs[name], progress=False)
    decoders = Decoders()

    def messages(path):
        got: dict = {}
        for schema, ch, m in iter_raw(path):
            got.setdefault(ch.topic, []).append((m.log_time, bytes(m.data), schema))
        return {t: sorted(v, key=lambda e: (e[0], e[1])) for t, v in got.items()}

    def close(a, b) -> bool:
        if isinstance(a, dict):
            return a.keys() == b.keys() and all(close(a[k], b[k]) for k in a)
        if isinstance(a, list | tuple):
            return len(a) == len(b) and all(close(x, y) for x, y in zip(a, b))
        if isinstance(a, np.ndarray) and a.dtype.kind == "f":
            return a.shape == b.shape and np.allclose(a, b, rtol=0, atol=1e-12, equal_nan=True)
        if isinstance(a, float):
            return a == pytest.approx(b, abs=1e-12, nan_ok=True)
        return bool(np.all(a == b))

    one, windows = messages(outs["one"]), messages(outs["windows"])
    assert one.keys() == windows.keys()
    differ = 0
    for topic in one:
        assert [m[0] for m in one[topic]] == [m[0] for m in windows[topic]], topic
        for (_, a, schema), (_, b, _) in zip(one[topic], windows[topic]):
            if a != b:
                differ += 1
                t, codec = decoders.get(schema)
                assert close(codec.decode(t, a), codec.decode(t, b)), topic
    assert len(one["/hdtfusion/aligned_skeleton"]) > 4000 and len(one["/tf"]) > 2000
    assert differ < 0.05 * sum(len(v) for v in one.values())


def test_read_streams_gives_in_one_pass_what_each_reader_gives(tmp_path):
    """Skeleton and signal topics read together: the series of read_skeleton_series and the chunks of
    read_signals; a topic of another kind, or missing, is refused with its name."""
    rng = np.random.default_rng(12)
    path = tmp_path / "r.mcap"
    with mcap_io.Recorder(path) as rec:
        for k in range(30):
            rec.write_skeleton("/x", hf.Skeleton(np.arange(1, 24), rng.normal(size=(23, 3)), 100.0 + k / 60, "xsens"))
            if k % 3 == 0:
                rec.write_signal("/eda", sensor="plux", unit="uS", sample_rate=100.0,
                                 stamps=100.0 + k / 60 + np.arange(10) / 100, values=rng.uniform(1, 5, 10))  # fmt: skip
    got = mcap_io.read_streams(path, skeletons=["/x"], signals=["/eda"])
    alone = mcap_io.read_skeleton_series(path, "/x")
    np.testing.assert_array_equal(got.skeletons["/x"].positions, alone.positions)
    np.testing.assert_array_equal(got.skeletons["/x"].stamps, alone.stamps)
    want = list(mcap_io.read_signals(path, "/eda"))
    assert len(got.signals["/eda"]) == len(want) == 10
    for a, b in zip(got.signals["/eda"], want):
        np.testing.assert_array_equal(a["values"], b["values"])
        np.testing.assert_array_equal(a["stamps"], b["stamps"])
    with pytest.raises(mcap_io.RecordingError, match="'/eda'.*not a skeleton"):
        mcap_io.read_streams(path, skeletons=["/eda"])
    with pytest.raises(mcap_io.RecordingError, match="no topic '/y'"):
        mcap_io.read_streams(path, signals=["/y"])


def test_a_recording_rewritten_in_place_is_read_anew(tmp_path):
    """The summary of a file is kept while the file is unchanged: one written again under the same
    name shows its own topics."""
    rng = np.random.default_rng(13)
    path = tmp_path / "r.mcap"
    for topic in ("/aa", "/bb"):  # the same length: the same size
        with open(path, "wb") as f:  # the same file, truncated and written again
            with mcap_io.Recorder(tmp_path / "tmp.mcap") as rec:
                rec.write_skeleton(topic, _skeleton(rng))
            f.write((tmp_path / "tmp.mcap").read_bytes())
        (tmp_path / "tmp.mcap").unlink()
        assert [t.topic for t in mcap_io.topics(path)] == [topic]
