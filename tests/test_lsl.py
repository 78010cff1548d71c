"""Lab Streaming Layer outlets and the skeleton inlet, over loopback (liblsl's machine scope)."""

import asyncio
import sys
import time

import numpy as np
import pytest
from hdtfusion.adapters.lsl import channels_of

import hdtfusion as hf
from hdtfusion.app import live
from hdtfusion.joints import KINECT_JOINTS, XSENS_SEGMENTS


def _inlet(pylsl, source_id: str, timeout: float = 5.0):
    found = pylsl.resolve_byprop("source_id", source_id, 1, timeout)
    assert found, f"no stream {source_id}"
    inlet = pylsl.StreamInlet(found[0])
    inlet.open_stream(timeout)
    return inlet


def _pull(inlet, n: int, timeout: float = 5.0):
    samples, stamps = [], []
    deadline = time.monotonic() + timeout
    while len(samples) < n and time.monotonic() < deadline:
        s, t = inlet.pull_chunk(timeout=0.1)
        samples += s
        stamps += t
    return np.array(samples), np.array(stamps)


def _signal(stream, unit, rate, values, t0):
    values = np.asarray(values, dtype=float)
    stamps = t0 + np.arange(len(values)) / rate
    return live.Item(
        stream,
        "signal",
        float(stamps[-1]),
        {
            "sensor": f"test_{stream}",
            "unit": unit,
            "stamps": stamps,
            "values": values,
            "sample_rate": rate,
        },
    )


def test_a_missing_pylsl_names_the_extra(monkeypatch):
    from hdtfusion.adapters.lsl import LslSink

    monkeypatch.setitem(sys.modules, "pylsl", None)
    with pytest.raises(hf.MissingExtraError, match=r"hdtfusion\[lsl\]") as info:
        LslSink(scope="machine")
    assert info.value.extra == "lsl"


def test_pylsl_without_liblsl_gives_a_clear_error(monkeypatch):
    from hdtfusion.adapters.lsl import _common

    def no_library(*args):
        raise RuntimeError("LSL binary library file was not found.")

    monkeypatch.setattr(_common, "require", no_library)
    with pytest.raises(hf.MissingExtraError, match="could not load liblsl.*PYLSL_LIB") as info:
        _common.pylsl()
    assert info.value.extra == "lsl"


def test_liblsl_is_configured_once_per_process(lsl):
    from hdtfusion.adapters.lsl import configure

    assert configure(**lsl.options) is lsl  # the same settings again: fine
    with pytest.raises(hf.ConfigError, match="reads its configuration once") as info:
        configure("site", lsl.options["session_id"])
    assert info.value.key == "session.lsl"
    with pytest.raises(hf.ConfigError, match="session.lsl.scope"):
        configure("galaxy")


def test_signal_outlets_carry_type_unit_rate_and_unix_mapped_stamps(lsl):
    from hdtfusion.adapters.lsl import LslSink

    sink = LslSink(prefix="t1", **lsl.options)
    t0 = time.time()
    ecg1 = _signal("ecg", "uV", 130.0, np.arange(73), t0)
    sink.write_item("polar_h10", ecg1)  # creates the outlet
    inlet = _inlet(lsl, "t1:polar_h10/ecg")
    info = inlet.info()
    assert (info.type(), info.channel_count(), info.nominal_srate()) == ("ECG", 1, 130.0)
    assert info.channel_format() == lsl.cf_float32
    assert channels_of(info) == [{"label": "ECG", "marker": "", "type": "ECG", "unit": "microvolts"}]
    offset = float(info.desc().child("hdtfusion").child_value("unix_minus_lsl_clock_s"))
    assert offset == pytest.approx(time.time() - lsl.local_clock(), abs=0.01)
    ecg2 = _signal("ecg", "uV", 130.0, -np.arange(73) * 1.5, t0 + 73 / 130)
    sink.write_item("polar_h10", ecg2)
    values, stamps = _pull(inlet, 73)
    assert values.shape == (73, 1)
    np.testing.assert_array_equal(values[:, 0], ecg2.payload["values"])
    np.testing.assert_allclose(stamps + offset, ecg2.payload["stamps"], atol=1e-6)
    # EDA: its own outlet, type and unit; a chunk with the wrong channel count is skipped, not sent
    sink.write_item("plux", _signal("ch1_eda", "uS", 1000.0, np.full(100, 2.5), t0))
    eda = _inlet(lsl, "t1:plux/ch1_eda")
    assert (eda.info().type(), channels_of(eda.info())[0]["unit"]) == ("EDA", "microsiemens")
    bad = _signal("ch1_eda", "uS", 1000.0, np.ones((10, 2)), t0 + 0.1)
    sink.write_item("plux", bad)
    sink.write_item("plux", _signal("ch1_eda", "uS", 1000.0, np.full(100, 3.0), t0 + 0.2))
    values, _ = _pull(eda, 100)
    assert values.shape == (100, 1) and np.all(values == 3.0)
    inlet.close_stream()
    eda.close_stream()
    sink.close()


def _aligned_step():
    rng = np.random.default_rng(1)
    cfg = hf.AlignerConfig.lab_default()
    T = hf.Transform.from_quaternion(
        np.array([0.1, -0.2, 0.5, 0.8]) / np.linalg.norm([0.1, -0.2, 0.5, 0.8]), [1.0, 2.0, 0.1]
    )
    mov_pos = rng.normal(size=(23, 3))
    ref_ids = np.arange(32)
    ref_pos = np.full((32, 3), np.nan)
    mov = hf.Skeleton(np.arange(1, 24), mov_pos, stamp=time.time(), frame_id="xsens")
    for r, m in zip(
        [*cfg.rotation_ids["kinect"], *cfg.translation_ids["kinect"]],
        [*cfg.rotation_ids["xsens"], *cfg.translation_ids["xsens"]],
    ):
        ref_pos[r] = T.apply(mov_pos[m - 1])
    ref = hf.Skeleton(ref_ids, ref_pos, stamp=mov.stamp, frame_id="world")
    return hf.SkeletonAligner(cfg).align_pair(ref, mov), mov, T


def test_aligned_skeleton_transform_and_diagnostics_outlets(lsl):
    from hdtfusion.adapters.lsl import LslSink, MocapLayout

    sink = LslSink(prefix="t2", **lsl.options)
    step, mov, T = _aligned_step()
    assert step.skipped is None
    aligned = mov.transformed(step.transform, "world")
    sink.write_aligned("xsens", aligned)
    sink.write_step(step, "world")
    skel_in = _inlet(lsl, "t2:xsens/aligned")
    tf_in = _inlet(lsl, "t2:transform")
    diag_in = _inlet(lsl, "t2:alignment")
    skips_in = _inlet(lsl, "t2:skips")
    info = skel_in.info()
    assert (info.type(), info.channel_count()) == ("MoCap", 69)
    chans = channels_of(info)
    assert chans[0] == {"label": "Pelvis_x", "marker": "Pelvis", "type": "PositionX", "unit": "meters"}
    assert [c["marker"] for c in chans[::3]] == list(XSENS_SEGMENTS.values())
    # a skeleton with a subset of the segments in another order fills its own channels, NaN elsewhere
    part = hf.Skeleton([5, 1], aligned.positions[[4, 0]], aligned.stamp + 0.1, "world")
    sink.write_aligned("xsens", aligned)
    sink.write_aligned("xsens", part)
    skipped = hf.AlignmentStep(
        step.stamp + 0.2, None, step.transform, "too few rotation pairs", float("nan"), 2, step.n_clusters, False, 0.0
    )
    sink.write_step(step, "world")
    sink.write_step(skipped, "world")
    values, stamps = _pull(skel_in, 2)
    layout = MocapLayout.from_channels(chans, "xsens")
    got = layout.skeleton(values[0], stamps[0], "world")
    assert got.system == "xsens"  # the layout's system, not a guess from the ids
    np.testing.assert_allclose(got.positions, aligned.positions, atol=1e-5)  # float32 channels
    second = layout.skeleton(values[1], stamps[1], "world")
    np.testing.assert_allclose(second.position_of([1, 5]), part.position_of([1, 5]), atol=1e-5)
    assert np.isnan(second.position_of([2])).all()
    tf, _ = _pull(tf_in, 1)
    assert tf_in.info().channel_count() == 7
    assert [c["type"] for c in channels_of(tf_in.info())][3:] == [f"Orientation{c}" for c in "ABCD"]
    x, y, z, w = step.transform.quat_xyzw
    np.testing.assert_allclose(tf[0], [*step.transform.translation, w, x, y, z], atol=1e-12)
    assert hf.Transform.from_quaternion([tf[0][4], tf[0][5], tf[0][6], tf[0][3]], tf[0][:3]).allclose(T, atol=1e-6)
    diag, _ = _pull(diag_in, 2)
    assert diag_in.info().channel_count() == 6
    assert diag[0][0] == 1.0 and diag[0][2] == step.n_rotation_pairs and diag[1][0] == 0.0
    marks, _ = _pull(skips_in, 1)
    assert marks.tolist() == [["too few rotation pairs"]]
    for inlet in (skel_in, tf_in, diag_in, skips_in):
        inlet.close_stream()
    sink.close()


def test_mocap_layout_reads_units_markers_and_refuses_what_it_cannot_map():
    from hdtfusion.adapters.lsl import MocapLayout

    chans = []
    for name in ("PELVIS", "SpineNavel"):
        chans += [
            {"label": f"{name}_{a}", "marker": name, "type": f"Position{a.upper()}", "unit": "millimeters"}
            for a in "xyz"
        ]
        chans.append({"label": f"{name}_conf", "marker": name, "type": "Confidence", "unit": ""})
    layout = MocapLayout.from_channels(chans, "kinect")
    s = layout.skeleton(np.array([1000, 2000, 3000, 2, 10, 20, 30, 3.0]), 5.0, "camera")
    assert s.ids.tolist() == [0, 1] and s.confidences.tolist() == [2, 3]
    np.testing.assert_allclose(s.positions, [[1, 2, 3], [0.01, 0.02, 0.03]])
    with pytest.raises(hf.InputError, match="Unknown kinect joint name 'Tail'"):
        MocapLayout.from_channels([{"marker": "Tail", "type": "PositionX", "unit": "m"}], "kinect")
    with pytest.raises(hf.InputError, match="'degrees' is not a length"):
        MocapLayout.from_channels([{"marker": "PELVIS", "type": "PositionX", "unit": "degrees"}], "kinect")
    with pytest.raises(hf.InputError, match=r"incomplete: joint ids \[0\]"):
        MocapLayout.from_channels(chans[:2], "kinect")
    with pytest.raises(hf.InputError, match="does not describe"):
        MocapLayout.from_channels([{"label": "EEG1", "type": "EEG"}], "kinect")
    # a description of more channels than a sample carries (the confidence of the second joint)
    assert MocapLayout.from_channels(chans, "kinect", 8).ids.tolist() == [0, 1]
    with pytest.raises(hf.InputError, match=r"channel 7 \('SpineNavel_conf'\) is described, but a sample carries 7"):
        MocapLayout.from_channels(chans, "kinect", 7)


def test_skeleton_source_reads_a_tracker_mocap_stream_in_host_time(lsl):
    """A body tracker publishing Kinect joints in millimetres with confidences becomes reference skeletons."""
    joints = [0, 1, 2, 26]
    info = lsl.StreamInfo("tracker", "MoCap", 4 * len(joints), 30.0, "float32", "test-tracker-1")
    chs = info.desc().append_child("channels")
    for j in joints:
        for kind, label, unit in [
            ("PositionX", "x", "mm"),
            ("PositionY", "y", "mm"),
            ("PositionZ", "z", "mm"),
            ("Confidence", "c", ""),
        ]:
            c = chs.append_child("channel")
            for k, v in (
                ("label", f"{KINECT_JOINTS[j]}_{label}"),
                ("marker", KINECT_JOINTS[j]),
                ("type", kind),
                ("unit", unit),
            ):
                c.append_child_value(k, v)
    outlet = lsl.StreamOutlet(info)
    rows = np.array(
        [[v for j in range(4) for v in (100.0 * j + 1, 100.0 * j + 2, 100.0 * j + 3, 2.0)]], dtype=np.float32
    )

    clocks = []
    pushed = {}  # joint 0's x (mm) -> the sender's LSL time stamp of that sample

    async def main():
        got = []
        src = live.source_factory("lsl_skeleton", "sources[0]")
        gen = src({"name": "tracker", "source_id": "test-tracker-1", "timeout": 5.0, **lsl.options})

        async def push():
            while True:
                await asyncio.sleep(1 / 30)
                rows[0, 0] += 1
                pushed[int(rows[0, 0])] = ts = lsl.local_clock()
                outlet.push_sample(rows[0], ts)

        pusher = asyncio.ensure_future(push())
        try:
            async for item in gen:
                if item.kind == "clock":
                    clocks.append(item.payload)
                    continue
                got.append(item)
                if len(got) == 5:
                    break
        finally:
            pusher.cancel()
            await gen.aclose()
        return got

    got = asyncio.run(asyncio.wait_for(main(), 30))
    assert len(got) == 5
    for item in got:
        assert (item.kind, item.role, item.stream) == ("skeleton", "reference", "markerless")
        s = item.payload
        assert s.ids.tolist() == joints and s.frame_id == "camera"
        np.testing.assert_allclose(
            s.positions[1:], [[0.101, 0.102, 0.103], [0.201, 0.202, 0.203], [0.301, 0.302, 0.303]], atol=1e-6
        )
        assert s.confidences.tolist() == [2, 2, 2, 2]
        # the sender's stamp mapped to Unix seconds by the announced offset (same machine: the
        # time correction is ~0), whenever the sample arrived
        sent = pushed[round(s.positions[0, 0] * 1000)]
        assert s.stamp == pytest.approx(sent + clocks[0].offset_s, abs=0.01)
    assert np.all(np.diff([it.payload.positions[0, 0] for it in got]) > 0)
    # the mapping of the sender's clock to host time was announced first: same machine, so it is
    # time.time() - local_clock() (the time correction is ~0)
    assert len(clocks) == 1 and clocks[0].scale == 1.0 and "tracker" in clocks[0].clock
    assert clocks[0].offset_s == pytest.approx(time.time() - lsl.local_clock(), abs=0.01)


def test_session_lsl_settings_are_checked_before_anything_starts():
    base = {"sources": [{"kind": "sim"}]}
    with pytest.raises(hf.ConfigError) as info:
        live.LiveConfig.from_dict({**base, "session": {"lsl": {"scop": "machine"}}})
    assert info.value.key == "session.lsl.scop"  # the unknown key itself
    with pytest.raises(hf.ConfigError) as info:
        live.LiveConfig.from_dict({**base, "session": {"lsl": {"scope": "planet"}}})
    assert info.value.key == "session.lsl.scope"
    assert live.LiveConfig.from_dict({**base, "session": {"lsl": True}}).lsl == {}


def test_a_bad_prefix_is_refused_before_any_source_starts(lsl):
    started = []

    async def never(options):
        started.append(1)
        yield  # pragma: no cover

    live.register_source("never", never)
    config = {"session": {"lsl": {"prefix": "a:b", **lsl.options}}, "sources": [{"kind": "never"}]}

    async def main():
        async with live.Session(config):
            pass

    with pytest.raises(hf.ConfigError, match="prefix") as info:
        asyncio.run(main())
    assert info.value.key == "session.lsl.prefix" and started == []


def test_a_session_reads_an_lsl_tracker_and_stops_it_cleanly(lsl):
    """The inlet source inside a session: skeletons arrive; cancelling it mid-pull closes the inlet."""
    joints = list(range(32))
    info = lsl.StreamInfo("tracker2", "MoCap", 3 * len(joints), 30.0, "float32", "test-tracker-2")
    chs = info.desc().append_child("channels")
    for j in joints:
        for axis in "XYZ":
            c = chs.append_child("channel")
            for k, v in (("marker", KINECT_JOINTS[j]), ("type", f"Position{axis}"), ("unit", "meters")):
                c.append_child_value(k, v)
    outlet = lsl.StreamOutlet(info)
    config = {
        "session": {"status": False},
        "sources": [{"kind": "lsl_skeleton", "name": "kinect", "source_id": "test-tracker-2", **lsl.options}],
    }

    async def main():
        async def push():
            row = np.ones(96, dtype=np.float32)
            while True:
                await asyncio.sleep(1 / 30)
                outlet.push_sample(row)

        pusher = asyncio.ensure_future(push())
        try:
            async with live.Session(config) as s:
                await s.wait(duration=2.0)
        finally:
            pusher.cancel()
        return s

    s = asyncio.run(asyncio.wait_for(main(), 30))
    st = s.stats["kinect/markerless"]
    assert st.count > 20 and st.last_value == "32 joints" and s.stats["kinect"].restarts == 0
    assert s.clocks["kinect"].scale == 1.0


def test_liblsl_log_lines_do_not_break_the_status_line(lsl, tmp_path):
    """A live session with LSL outlets, run as a user runs it: liblsl's INFO lines stay quiet."""
    import os
    import subprocess

    cfg = tmp_path / "s.yaml"
    sid = f"{lsl.options['session_id']}-cli"
    cfg.write_text(
        f"session: {{status: true, lsl: {{scope: machine, session_id: {sid}}}}}\n"
        "sources:\n  - {kind: sim, speed: 50, duration_s: 10}\n"
    )
    env = dict(os.environ, LSLAPICFG="")
    out = subprocess.run(
        [sys.executable, "-m", "hdtfusion", "live", "--config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "alignment steps" in out.stdout
    assert "INFO|" not in out.stderr and "api_config" not in out.stderr, out.stderr[:500]
    assert "LSL scope machine: discovery stays on this host" in out.stderr  # said when the session starts


def test_machine_scope_says_what_it_cannot_confine(lsl):
    """liblsl cannot bind its sockets to loopback: the sink says so, for the session to print."""
    from hdtfusion.adapters.lsl import LslSink

    sink = LslSink("scope-test", **lsl.options)
    try:
        assert "listen on every interface" in sink.notice and "cannot bind to loopback" in sink.notice
    finally:
        sink.close()
    other = LslSink.check_options({"scope": None})
    assert other == {"scope": None}


def test_hrv_and_eda_indicator_outlets_carry_their_type_and_units(lsl):
    from hdtfusion.adapters.lsl import LslSink

    from hdtfusion.app.indicators import EDA_NAMES, HRV_NAMES
    from hdtfusion.streams import Item

    sink = LslSink(prefix="t9", **lsl.options)
    t0 = time.time()
    values = [72.0, 25.0, 30.0, 4.0, 833.0, 400.0, 300.0, 1.33, 70.0, 1.0, 0.98]
    sink.write_item("hdtfusion", Item("hrv", "indicators", t0, {"names": list(HRV_NAMES), "values": values}))
    eda_values = [4.2, 3.0, 3.0, 0.3, 1200.0]
    sink.write_item("hdtfusion", Item("eda", "indicators", t0, {"names": list(EDA_NAMES), "values": eda_values}))
    hrv, eda = _inlet(lsl, "t9:hdtfusion/hrv"), _inlet(lsl, "t9:hdtfusion/eda")
    assert (hrv.info().name(), hrv.info().type(), hrv.info().channel_count()) == ("t9 hrv", "HRV", len(HRV_NAMES))
    units = {c["label"]: c["unit"] for c in channels_of(hrv.info())}
    assert units["heart_rate_bpm"] == "bpm" and units["rmssd_ms"] == "ms" and units["lf_ms2"] == "ms^2"
    assert units["quality"] == "share"
    assert (eda.info().type(), {c["label"]: c["unit"] for c in channels_of(eda.info())}["tonic_uS"]) == ("EDA", "uS")
    sink.write_item("hdtfusion", Item("hrv", "indicators", t0 + 5, {"names": list(HRV_NAMES), "values": values}))
    got, _ = _pull(hrv, 1)
    np.testing.assert_allclose(got[0], values)
    hrv.close_stream()
    eda.close_stream()
    sink.close()


def test_every_indicator_column_has_its_unit():
    """The units the indicator outlets give their channels, for each stream's columns (the workcell's
    too: a zone index, seconds, metres, a flag and a share, not degrees)."""
    from hdtfusion.adapters.lsl.outlets import indicator_unit

    from hdtfusion.app.workcell_live import NAMES as WORKCELL

    assert [indicator_unit(n) for n in WORKCELL] == ["index", "s", "m", "flag", "share"]
    assert indicator_unit("quality") == "share" and indicator_unit("trunk_flexion") == "degrees"
    assert indicator_unit("rmssd_ms") == "ms" and indicator_unit("lf_hf") == "ratio"
