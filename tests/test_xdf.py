"""XDF in: files written from the format's specification, read with pyxdf, converted to MCAP."""

import numpy as np
import pytest
from hdtfusion.adapters import mcap_io
from hdtfusion.adapters.xdf.writer import XdfWriter
from hypothesis import given, settings
from hypothesis import strategies as st

import hdtfusion as hf
from hdtfusion.app.cli import main
from hdtfusion.app.sim import ScenarioConfig, simulate
from hdtfusion.joints import joint_name

pytest.importorskip("pyxdf", reason="the [xdf] extra is not installed")
from hdtfusion.adapters import xdf

SENDER_TO_RECORDER = 3.25  # the ClockOffset chunks: recorder clock = sender clock + this
UNIX_MINUS_LSL = 1.7e9  # what the sender's hdtfusion outlets say


def _mocap_channels(system, ids, unit):
    return [
        {
            "label": f"{joint_name(system, j)}_{a}",
            "marker": joint_name(system, j),
            "type": f"Position{a.upper()}",
            "unit": unit,
        }
        for j in ids
        for a in "xyz"
    ]


@pytest.fixture(scope="module")
def session_xdf(tmp_path_factory):
    """70 s of the simulated lab as LabRecorder would have it: the Kinect and MVN skeletons as MoCap
    streams (mm and m), the strap's ECG and RR and the PLUX EDA as numeric streams, markers as strings."""
    sim = simulate(ScenarioConfig(duration_s=70.0, seed=4, outage_s=0, start_time=UNIX_MINUS_LSL + 500.0))
    w = XdfWriter()
    own = {"unix_minus_lsl_clock_s": repr(UNIX_MINUS_LSL)}
    to_lsl = -UNIX_MINUS_LSL  # sender's LSL clock = Unix - UNIX_MINUS_LSL
    hb = sim.markerless_has_body
    kin = sim.markerless_positions[hb]
    w.add_stream(
        1,
        "Azure Kinect body",
        "MoCap",
        96,
        30.0,
        "float32",
        {
            "channels": {"channel": _mocap_channels("kinect", range(32), "mm")},
            "hdtfusion": dict(own, frame_id="depth_camera_link"),
        },
    )
    w.samples(1, sim.markerless_stamps[hb] + to_lsl, 1000.0 * kin.reshape(len(kin), -1))
    w.add_stream(
        2,
        "Xsens MVN",
        "MoCap",
        69,
        60.0,
        "float32",
        {"channels": {"channel": _mocap_channels("xsens", range(1, 24), "m")}},
    )
    w.samples(2, sim.inertial_stamps + to_lsl, sim.inertial_positions.reshape(len(sim.inertial_stamps), -1))
    ph = sim.physiology
    start = sim.config.start_time
    ecg_t = start + np.arange(len(ph.ecg_uV)) / 130.0
    w.add_stream(
        3,
        "strap ecg",
        "ECG",
        1,
        130.0,
        "float32",
        {"channels": {"channel": [{"label": "ECG", "unit": "microvolts", "type": "ECG"}]}},
    )
    w.samples(3, ecg_t + to_lsl, ph.ecg_uV[:, None])
    w.add_stream(
        4, "strap rr", "RR", 1, 0.0, "double64", {"channels": {"channel": [{"label": "RR", "unit": "seconds"}]}}
    )
    w.samples(4, start + ph.rr_notified_s + to_lsl, ph.rr_s[:, None])
    eda_t = start + np.arange(len(ph.eda_uS)) / ph.eda_hz
    w.add_stream(
        5,
        "plux eda",
        "EDA",
        1,
        ph.eda_hz,
        "float32",
        {"channels": {"channel": [{"label": "EDA", "unit": "microsiemens"}]}},
    )
    w.samples(5, eda_t + to_lsl, ph.eda_uS[:, None])
    w.add_stream(6, "events", "Markers", 1, 0.0, "string")
    w.samples(6, [start + 10.0 + to_lsl], [["task start"]])
    for sid in range(1, 7):
        for t in (0.0, 35.0, 70.0):
            w.clock_offset(sid, start + t + to_lsl + SENDER_TO_RECORDER, SENDER_TO_RECORDER)
    path = tmp_path_factory.mktemp("xdf") / "session.xdf"
    w.save(path)
    return path, sim


def test_read_xdf_maps_every_stream_to_unix_time_through_the_clock_offsets(session_xdf):
    path, sim = session_xdf
    rec = xdf.read_xdf(path)
    by_name = {s.name: s for s in rec.streams}
    assert rec.unix_offset_s == pytest.approx(UNIX_MINUS_LSL - SENDER_TO_RECORDER)
    kin = by_name["Azure Kinect body"]
    assert kin.unix and kin.is_skeleton and kin.system() == "kinect"
    np.testing.assert_allclose(kin.stamps, sim.markerless_stamps[sim.markerless_has_body], atol=1e-5)
    skels = kin.skeletons()
    assert skels[0].frame_id == "depth_camera_link" and skels[0].system == "kinect"
    np.testing.assert_allclose(
        skels[5].positions, sim.markerless_positions[sim.markerless_has_body][5], atol=1e-6, equal_nan=True
    )
    mvn = by_name["Xsens MVN"]
    # the stream's name as a valid tf2 frame id (it was "Xsens MVN", with the space, on /tf)
    assert mvn.system() == "xsens" and mvn.skeletons()[0].frame_id == "Xsens_MVN"
    assert mvn.skeletons()[0].system == "xsens"
    np.testing.assert_allclose(mvn.stamps, sim.inertial_stamps, atol=1e-5)
    ecg = by_name["strap ecg"]
    assert ecg.unit == "uV" and not ecg.is_skeleton and ecg.topic == "/xdf/strap_ecg"
    np.testing.assert_allclose(ecg.values[:, 0], sim.physiology.ecg_uV)
    assert not by_name["events"].is_numeric and by_name["events"].values == [["task start"]]
    assert "Azure Kinect body (MoCap" in repr(rec)


def test_convert_gives_a_recording_that_align_and_wellbeing_read(session_xdf, tmp_path, capsys):
    path, sim = session_xdf
    out = tmp_path / "session.mcap"
    assert main(["convert", str(path), "-o", str(out), "-q"]) == 0
    said = capsys.readouterr().out
    assert "stamps in Unix time" in said and "not converted (strings): events" in said
    topics = {t.topic: t for t in mcap_io.topics(out)}
    assert topics["/xdf/Azure_Kinect_body"].count == int(sim.markerless_has_body.sum())
    assert topics["/xdf/Xsens_MVN"].count == len(sim.inertial_stamps)
    rr = np.concatenate([c["values"] for c in mcap_io.read_signals(out, "/xdf/strap_rr")])
    np.testing.assert_allclose(rr, sim.physiology.rr_s)
    aligned = tmp_path / "aligned.mcap"
    assert main(["align", str(out), "-o", str(aligned), "-q"]) == 0
    assert mcap_io.topics(aligned)  # and the estimate is where the truth is:
    *_, last = mcap_io.read_skeletons(aligned, "/hdtfusion/aligned_skeleton")
    truth = sim.truth_inertial_world[-1]
    world = sim.T_world_camera.apply(last.positions)
    assert np.linalg.norm(world[0] - truth[0]) < 0.1
    wb = tmp_path / "wb"
    assert main(["wellbeing", str(out), "-o", str(wb), "-q", "--no-plots"]) == 0
    report = (wb / "report.md").read_text()
    assert "## Ergonomics" in report and "## Heart-rate variability" in report and "## Electrodermal activity" in report
    assert main(["convert", str(path), "-o", str(out), "-q"]) == 2  # never over an existing file


def test_hdtfusions_own_lsl_streams_round_trip(lsl, tmp_path):
    """What a live session's LslSink publishes, recorded as LabRecorder does (the outlets' own
    stream headers, their samples on the LSL clock), comes back on the session's topics."""
    from hdtfusion.adapters.lsl import LslSink

    from hdtfusion.streams import Item

    sim = simulate(ScenarioConfig(duration_s=6.0, seed=5, outage_s=0))
    sink = LslSink(prefix="rt", **lsl.options)
    chunks = [(t, s, f) for t, s, f in sim.physiology.chunks(1.79e9) if s == "ecg"][:3]
    for _, stream, fields in chunks:
        sink.write_item("polar_h10", Item(stream, "signal", float(fields["stamps"][-1]), fields))
    skel = next(sim.inertial_skeletons())
    skel = hf.Skeleton(skel.ids, skel.positions, 1.79e9 + 0.5, "depth_camera_link")
    sink.write_aligned("sim", skel)
    w = XdfWriter()
    w.add_stream_xml(1, sink.outlets["polar_h10/ecg"].get_info().as_xml(), "float32")
    stamps = np.concatenate([f["stamps"] for _, _, f in chunks])
    values = np.concatenate([f["values"] for _, _, f in chunks])
    w.samples(1, stamps - sink.offset, values[:, None])
    w.add_stream_xml(2, sink.outlets["sim/aligned"].get_info().as_xml(), "float32")
    w.samples(2, [skel.stamp - sink.offset], [skel.positions.reshape(-1)])
    for sid in (1, 2):  # LabRecorder measures each stream's clock offset (here: the same host)
        w.clock_offset(sid, float(stamps[0] - sink.offset), 0.0)
    sink.close()
    path = tmp_path / "own.xdf"
    w.save(path)
    out = tmp_path / "own.mcap"
    xdf.convert(path, out, progress=False)
    chunks_back = list(mcap_io.read_signals(out, "/polar_h10/ecg"))
    assert {c["unit"] for c in chunks_back} == {"uV"} and {c["sample_rate"] for c in chunks_back} == {130.0}
    np.testing.assert_allclose(np.concatenate([c["values"] for c in chunks_back]), values)
    np.testing.assert_allclose(np.concatenate([c["stamps"] for c in chunks_back]), stamps, atol=1e-4)
    (back,) = list(mcap_io.read_skeletons(out, "/sim/aligned"))
    assert back.frame_id == "depth_camera_link" and back.stamp == pytest.approx(skel.stamp, abs=1e-6)
    np.testing.assert_allclose(back.positions, skel.positions, rtol=1e-6)


def test_bad_xdf_input_is_refused(tmp_path):
    with pytest.raises(hf.InputError, match="No such XDF file"):
        xdf.read_xdf(tmp_path / "none.xdf")
    bad = tmp_path / "bad.xdf"
    bad.write_bytes(b"MCAP0000")
    with pytest.raises(hf.InputError, match="not an XDF file"):
        xdf.read_xdf(bad)
    cut = tmp_path / "cut.xdf"
    w = XdfWriter()
    w.add_stream(1, "x", "EEG", 2, 100.0, "float32")
    w.samples(1, [1.0, 1.01], [[1, 2], [3, 4]])
    w.save(cut)
    cut.write_bytes(cut.read_bytes()[:-5])
    try:
        rec = xdf.read_xdf(cut)  # pyxdf reads what is whole; at worst an InputError, never another error
    except hf.InputError:
        pass
    else:
        assert all(len(s.stamps) <= 2 for s in rec.streams)
    mocap = XdfWriter()
    mocap.add_stream(
        1, "odd", "MoCap", 3, 0.0, "float32", {"channels": {"channel": _mocap_channels("kinect", [0], "furlong")}}
    )
    mocap.samples(1, [1.0], [[1, 2, 3]])
    mocap.save(tmp_path / "odd.xdf")
    (stream,) = xdf.read_xdf(tmp_path / "odd.xdf").streams
    with pytest.raises(hf.InputError, match="neither Azure Kinect nor Xsens MVN|not a length"):
        stream.skeletons()
    # a header of two channels that describes three: the samples have no Z to read
    narrow = XdfWriter()
    narrow.add_stream(
        1, "narrow", "MoCap", 2, 0.0, "float32", {"channels": {"channel": _mocap_channels("kinect", [0], "m")}}
    )
    narrow.samples(1, [1.0], [[1, 2]])
    narrow.save(tmp_path / "narrow.xdf")
    (stream,) = xdf.read_xdf(tmp_path / "narrow.xdf").streams
    with pytest.raises(hf.InputError, match=r"XDF stream 'narrow': channel 2 .* a sample carries 2 channels"):
        stream.skeletons()


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=300))
def test_garbage_after_the_magic_gives_an_input_error_or_streams(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "x.xdf"
    path.write_bytes(b"XDF:" + data)
    try:
        rec = xdf.read_xdf(path)
    except hf.InputError:
        return
    for s in rec.streams:  # whatever was read is whole: one row of values per stamp
        assert len(s.values) == len(s.stamps), s.name


def _one_stream_xdf(path, *, srate=100.0, stamps=(1.0, 1.01, 1.02), desc=None, xml=None):
    w = XdfWriter()
    if xml is not None:
        w.add_stream_xml(1, xml, "float32")
    else:
        w.add_stream(1, "EDA", "EDA", 1, srate, "float32", desc=desc)
    w.samples(1, list(stamps), [[4.0]] * len(stamps))
    w.save(path)
    return path


@pytest.mark.parametrize(
    ("make", "says"),
    [
        (lambda p: _one_stream_xdf(p, stamps=(1.0, float("nan"), 1.02)), "time stamps are not finite seconds"),
        (lambda p: _one_stream_xdf(p, stamps=(1.0, 1e300, 1e300)), "time stamps are not finite seconds"),
        (lambda p: _one_stream_xdf(p, srate=float("inf")), "nominal_srate"),
        (lambda p: _one_stream_xdf(p, desc={"hdtfusion": {"unix_minus_lsl_clock_s": "abc"}}), "header value"),
        (
            lambda p: _one_stream_xdf(
                p,
                xml="<?xml version='1.0'?><info><name>EDA</name><type>EDA</type><channel_count>1</channel_count>"
                "<nominal_srate>100</nominal_srate><channel_format>float32</channel_format>"
                "<desc>just text</desc></info>",
            ),
            "",
        ),
    ],
    ids=["nan-stamp", "huge-stamps", "inf-srate", "bad-offset", "desc-as-text"],
)
def test_convert_checks_the_xdf_before_writing(tmp_path, capsys, make, says):
    """297 of 2,231 mutated XDF files ended in a traceback (struct.error, OverflowError, ValueError,
    AttributeError) while convert was writing: now each is refused with one line before any output,
    or converted."""
    from hdtfusion.app.cli import main

    src = make(tmp_path / "bad.xdf")
    out = tmp_path / "out.mcap"
    rc = main(["convert", str(src), "-o", str(out), "-q"])
    err = capsys.readouterr().err
    if says:
        assert rc == 2 and says in err and "Traceback" not in err, err
        assert not out.exists() and not list(tmp_path.glob("out.partial*"))
    else:
        assert rc in (0, 2) and "Traceback" not in err, err


def test_demo_xdf_closes_the_loop_through_convert_and_align(tmp_path, capsys):
    """``hdtfusion demo --xdf`` writes the simulated session as LabRecorder would record hdtfusion's
    LSL streams; ``convert`` puts every stream back on its topic in Unix time; ``align`` aligns it."""
    x, out = tmp_path / "s.xdf", tmp_path / "s.mcap"
    demo = ["demo", "--duration", "40", "--seed", "2", "--no-plots", "--out", str(tmp_path / "d")]
    assert main([*demo, "--xdf", str(x)]) == 0
    assert "hdtfusion convert" in capsys.readouterr().err
    assert main(["convert", str(x), "-o", str(out)]) == 0
    counts = {t.topic: t for t in mcap_io.topics(out)}
    assert {"/markerless/skeleton", "/xsens/skeleton", "/polar_h10/ecg", "/polar_h10/rr", "/plux/ch1_eda"} <= set(
        counts
    )
    sim = simulate(ScenarioConfig(duration_s=40.0, seed=2))
    assert counts["/xsens/skeleton"].start == pytest.approx(sim.inertial_stamps[0], abs=1e-6)  # Unix time back
    skel = next(mcap_io.read_skeletons(out, "/markerless/skeleton"))
    assert skel.frame_id == "depth_camera_link" and len(skel) == 32
    assert main(["align", str(out), "-o", str(tmp_path / "a.mcap"), "-q"]) == 0
    again = ["demo", "--duration", "40", "--no-plots", "--out", str(tmp_path / "d2"), "--xdf", str(x)]
    assert main(again) == 2 and "pass --force" in capsys.readouterr().err  # never over an existing file
    assert not (tmp_path / "d2").exists()  # refused before the work


def test_a_sample_count_the_bytes_cannot_hold_is_refused_before_pyxdf_allocates(tmp_path):
    """A Samples chunk that says 10^12 samples of 96 channels (what a flipped byte can make) while its
    bytes hold two is refused by our walk of the chunks, naming it, before pyxdf reads anything."""
    import struct

    w = XdfWriter()
    w.add_stream(1, "mocap", "MoCap", 96, 30.0, "float32")
    two = b"".join(b"\x08" + struct.pack("<d", t) + np.zeros(96, "<f4").tobytes() for t in (1.0, 2.0))
    content = struct.pack("<I", 1) + b"\x08" + struct.pack("<Q", 10**12) + two
    chunk = b"\x04" + struct.pack("<I", len(content) + 2) + struct.pack("<H", 3) + content
    path = tmp_path / "huge.xdf"
    w.save(path)
    path.write_bytes(path.read_bytes() + chunk)
    with pytest.raises(hf.InputError, match="declares 1,000,000,000,000 samples"):
        xdf.read_xdf(path)


def test_the_chunk_walk_refuses_impossible_headers_and_lengths(tmp_path):
    w = XdfWriter()
    w.add_stream(1, "wide", "EEG", 10**12, 100.0, "float32")
    path = tmp_path / "wide.xdf"
    w.save(path)
    with pytest.raises(hf.InputError, match="channels"):
        xdf.check_chunks(path)
    path.write_bytes(b"XDF:" + b"\x08" + (10**15).to_bytes(8, "little") + b"\x01\x00")
    with pytest.raises(hf.InputError, match="says"):
        xdf.check_chunks(path)


def test_a_damaged_samples_chunk_is_one_warning_not_pyxdfs_traceback(tmp_path, caplog, capfd):
    """A sample whose stamp size byte is cut to 0: pyxdf loses its place, logs a traceback and skips
    to the next boundary chunk (the second stream is lost). The reader says so in one warning."""
    w = XdfWriter()
    w.add_stream(1, "a", "EEG", 2, 100.0, "float32")
    w.samples(1, 1.0 + np.arange(5) / 100, np.ones((5, 2)))
    w.add_stream(2, "b", "EEG", 1, 100.0, "float32")
    w.samples(2, 1.0 + np.arange(5) / 100, np.ones((5, 1)))
    path = tmp_path / "damaged.xdf"
    w.save(path)
    data = bytearray(path.read_bytes())
    at = bytes(data).index(b"\x03\x00\x01\x00\x00\x00\x01\x05\x08")  # Samples of stream 1: 5, the first stamp's size
    data[at + 8] = 0
    path.write_bytes(bytes(data))
    with pytest.warns(RuntimeWarning, match=r"damaged: pyxdf skipped forward .* what lay between is lost"):
        rec = xdf.read_xdf(path)
    assert [s.name for s in rec.streams] == ["a"]
    assert not [r for r in caplog.records if r.name.startswith("pyxdf")]
    assert "Traceback" not in capfd.readouterr().err


def test_an_empty_unit_element_is_refused_with_one_line(tmp_path, capsys):
    """``<unit/>`` is read as an empty mapping: convert printed ``AttributeError: 'dict' object has no
    attribute 'strip'``; now an empty unit is read as no unit, which the layout takes for metres, as
    it does a channel without a unit element."""
    from hdtfusion.adapters.lsl.inlet import MocapLayout

    from hdtfusion.app.cli import main

    chans = "".join(
        f"<channel><label>{joint_name('kinect', 0)}_{a}</label><marker>{joint_name('kinect', 0)}</marker>"
        f"<type>Position{a.upper()}</type>{'<unit/>' if a == 'y' else '<unit>m</unit>'}</channel>"
        for a in "xyz"
    )
    xml = (
        "<?xml version='1.0'?><info><name>body</name><type>MoCap</type><channel_count>3</channel_count>"
        "<nominal_srate>30</nominal_srate><channel_format>float32</channel_format>"
        f"<desc><channels>{chans}</channels></desc></info>"
    )
    w = XdfWriter()
    w.add_stream_xml(1, xml, "float32")
    w.samples(1, [1.0, 1.1], [[0.1, 0.2, 0.3]] * 2)
    w.save(tmp_path / "u.xdf")
    (stream,) = xdf.read_xdf(tmp_path / "u.xdf").streams
    without = [{k: v for k, v in ch.items() if k != "unit"} if k == 1 else ch for k, ch in enumerate(stream.channels)]
    got, want = MocapLayout.from_channels(stream.channels, "kinect"), MocapLayout.from_channels(without, "kinect")
    assert all(np.array_equal(a, b) for a, b in zip(vars(got).values(), vars(want).values()))
    assert main(["convert", str(tmp_path / "u.xdf"), "-o", str(tmp_path / "u.mcap"), "-q"]) == 0
    assert "Traceback" not in capsys.readouterr().err
