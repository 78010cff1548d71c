"""Live sessions: configuration checks, sources together, recording, a failing source."""

import asyncio
import json
import logging
import math
import textwrap
import threading
import time

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion.app import live

from .fake_polar import FakeH10, find
from .test_plux import FAKE_PLUX

pytest.importorskip("zstandard", reason="the [mcap] extra is not installed")
from hdtfusion.adapters import mcap_io


def test_config_mistakes_are_refused_naming_the_key(tmp_path):
    cases = [
        ({"sources": [{"kind": "telepathy"}]}, "sources[0].kind", "unknown source kind"),
        ({"sources": []}, "sources", "non-empty list"),
        ({"session": {"durtion": 5}, "sources": [{"kind": "sim"}]}, "session.durtion", "unknown key"),
        ({"aligner": {"weight": 2}, "sources": [{"kind": "sim"}]}, "aligner.weight", r"\(0.0, 1.0\]"),
        ({"sources": [{"kind": "sim"}, {"kind": "sim"}]}, "sources[1]", "distinct"),
        ({"sources": [{"kind": "sim"}], "extra": 1}, "extra", "unknown key"),
    ]
    for data, key, match in cases:
        with pytest.raises(hf.ConfigError, match=match) as info:
            live.LiveConfig.from_dict(data)
        assert info.value.key == key
    p = tmp_path / "s.yaml"
    p.write_text("sources: [{kind: sim}]\nsession: {duration: -1}\n")
    with pytest.raises(hf.ConfigError, match="session.duration") as info:
        live.LiveConfig.from_yaml(p)
    assert str(p) in str(info.value)
    p.write_text("sources: [{kind: sim\n")
    with pytest.raises(hf.ConfigError, match="not valid YAML") as info:
        live.LiveConfig.from_yaml(p)
    assert info.value.path == str(p)
    with pytest.raises(hf.ConfigError, match="cannot read the session configuration"):
        live.LiveConfig.from_yaml(tmp_path / "absent.yaml")


async def _foxglove_client(port: int, topics: list[str], n: int, seconds: float = 10.0):
    """Subscribe to ``topics`` on a Foxglove WebSocket server on 127.0.0.1; the advertised channels and
    the first ``n`` message-data frames."""
    import json as _json

    import websockets

    async with websockets.connect(
        f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
    ) as ws:
        channels, data = {}, []
        loop = asyncio.get_running_loop()
        deadline = loop.time() + seconds
        subscribed = False
        while loop.time() < deadline and len(data) < n:
            try:
                msg = await asyncio.wait_for(ws.recv(), 1.0)
            except asyncio.TimeoutError:
                continue
            if isinstance(msg, str):
                body = _json.loads(msg)
                if body.get("op") == "advertise":
                    channels.update({c["topic"]: c for c in body["channels"]})
                if not subscribed and all(t in channels for t in topics):
                    subs = [{"id": k + 1, "channelId": channels[t]["id"]} for k, t in enumerate(topics)]
                    await ws.send(_json.dumps({"op": "subscribe", "subscriptions": subs}))
                    subscribed = True
            elif msg and msg[0] == 1:  # message data: opcode, subscription id, log time, payload
                data.append(msg)
    return channels, data


class _LslConsumer(threading.Thread):
    """An LSL inlet on this machine that collects the samples of the given source ids."""

    def __init__(self, pylsl, source_ids):
        super().__init__(daemon=True)
        self.pylsl, self.source_ids = pylsl, list(source_ids)
        self.stop = threading.Event()
        self.samples = {sid: [] for sid in self.source_ids}
        self.infos = {}

    def run(self):
        inlets = {}
        while not self.stop.is_set():
            for sid in self.source_ids:
                if sid not in inlets:
                    found = self.pylsl.resolve_byprop("source_id", sid, 1, 0.2)
                    if found:
                        inlets[sid] = self.pylsl.StreamInlet(found[0])
                        self.infos[sid] = inlets[sid].info(5.0)
            for sid, inlet in inlets.items():
                chunk, _ = inlet.pull_chunk(timeout=0.05)
                self.samples[sid] += chunk
        for inlet in inlets.values():
            inlet.close_stream()


SPEED = 4.0  # the end-to-end session runs its sources this much faster than real time


def _count(session, key: str) -> int:
    st = session.stats.get(key)
    return st.count if st is not None else 0


async def until(condition, timeout: float = 120.0, describe=lambda: "") -> None:
    """Wait for ``condition()`` (an event of the session), failing the test after ``timeout`` seconds
    instead of hanging it; no assertion on how long it took."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"the session did not get there in {timeout} s: {describe()}")
        await asyncio.sleep(0.05)


def test_end_to_end_session_records_and_shares_every_stream(tmp_path, monkeypatch, lsl):
    """10 s of replay at 4x + a fake Polar H10 at 4x its pace + a fake PLUX hub, in 2.5 s of wall
    clock: one MCAP file with every stream on one monotonic host clock, the aligned skeleton and the
    ECG on LSL inlets, Foxglove over WebSocket."""
    pytest.importorskip("websockets", reason="websockets (a dev dependency) is not installed")
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session

    sim = simulate(ScenarioConfig(duration_s=30.0, seed=3, outage_s=0))
    rec = tmp_path / "rec.mcap"
    write_session(rec, sim, progress=False, markers=False)
    api = tmp_path / "plux-api"
    api.mkdir()
    (api / "plux.py").write_text(FAKE_PLUX)
    monkeypatch.setenv("FAKE_PLUX_SCRIPT", json.dumps({"samples": 100_000}))
    out = tmp_path / "live.mcap"
    config = {
        "session": {
            "output": str(out),
            "status": False,
            "lsl": {"prefix": "e2e", **lsl.options},
            "foxglove": {"host": "127.0.0.1", "port": 0},
        },
        "sources": [
            {"kind": "mcap_replay", "path": str(rec), "speed": SPEED},
            {
                "kind": "polar_h10",
                "address": "A0:9E:1A:00:00:01",
                "ecg": True,
                "hr": True,
                "timeout": 2.0,
                "client_factory": FakeH10(frames=40, period=73 / 130 / SPEED),  # SPEED x the strap's pace
                "device_finder": find,
            },
            {"kind": "plux", "address": "BTH00:07:80:4D:2E:76", "channels": {1: "eda"}, "api_path": str(api)},
        ],
    }
    consumer = _LslConsumer(lsl, ["e2e:mcap_replay/aligned", "e2e:polar_h10/ecg", "e2e:transform"])

    async def main():
        opened = time.time_ns()
        async with live.Session(config) as s:
            consumer.start()
            port = next(k for k in s.sinks if hasattr(k, "port")).port
            fox = asyncio.ensure_future(_foxglove_client(port, ["/mcap_replay/markerless", "/tf"], 5))
            # until every stream has come, whatever the machine's load (the replay lasts 7.5 s)
            await until(lambda: s.steps > 200 and _count(s, "polar_h10/ecg") > 10 and _count(s, "plux/ch1_eda") > 5)
            channels, data = await fox
        closed = time.time_ns()
        consumer.stop.set()
        consumer.join(10)
        return s, channels, data, opened, closed

    s, channels, data, opened, closed = asyncio.run(asyncio.wait_for(main(), 90))
    assert s.steps > 200
    assert s.stats["mcap_replay/markerless"].count > 200 and s.stats["polar_h10/ecg"].count > 10
    assert s.stats["plux/ch1_eda"].count > 5
    assert s.status_line().count("Hz") >= 4
    # the MCAP file: every stream, each on a monotonic host clock within the session
    topics = {t.topic: t for t in mcap_io.topics(out)}
    for topic in (
        "/mcap_replay/markerless",
        "/mcap_replay/inertial",
        "/polar_h10/ecg",
        "/polar_h10/hr",
        "/plux/ch1_eda",
        "/hdtfusion/alignment",
        "/hdtfusion/aligned_skeleton",
        "/tf",
    ):
        assert topics[topic].count > 0, topic
    times = {}
    for _, ch, msg in mcap_io.iter_raw(out):
        times.setdefault(ch.topic, []).append(msg.log_time)
    for topic, ts in times.items():
        assert np.all(np.diff(ts) >= 0), topic
    # (the fake PLUX delivers faster than real time, so its clock-mapped stamps run ahead; the
    # replay and the strap are paced in host time)
    # (and so do the EDA windows computed from it)
    paced = [
        v
        for k, v in times.items()
        if k.startswith(("/mcap_replay", "/hdtfusion", "/tf", "/polar")) and k != "/hdtfusion/eda"
    ]
    assert topics["/hdtfusion/eda"].count > 0  # the EDA windows of the PLUX stream
    first, last = min(min(v) for v in paced), max(max(v) for v in paced)
    assert (last - first) / 1e9 > 8.0 / SPEED  # the whole 2.5 s, at least
    assert opened - 0.5e9 < first and last < closed + 0.5e9  # host time, within the session
    # each source's clock mapping is recorded: host = scale * source clock + offset
    clocks = {t: list(mcap_io.read_signals(out, f"/{t}/clock")) for t in ("mcap_replay", "polar_h10", "plux")}
    (replay,) = clocks["mcap_replay"]
    assert replay["values"].tolist()[0][1] == 1.0 / SPEED and "recorded stamp" in replay["sensor"]
    first_ref = next(mcap_io.read_skeletons(rec, "/markerless/skeleton"))
    first_live = next(mcap_io.read_skeletons(out, "/mcap_replay/markerless"))
    offset, scale = replay["values"][0]
    assert first_live.stamp == pytest.approx(scale * first_ref.stamp + offset, abs=1e-6)
    strap = clocks["polar_h10"][-1]["values"][0]
    ecg = list(mcap_io.read_signals(out, "/polar_h10/ecg"))[-1]
    assert strap[1] == 1.0
    assert ecg["stamps"] - ecg["sensor_stamps_ns"] / 1e9 == pytest.approx(np.full(73, strap[0]), abs=2e-4)
    assert clocks["plux"][0]["values"][0][1] == pytest.approx(1 / 1000) and clocks["plux"][0]["unit"] == "s"
    with pytest.raises(mcap_io.RecordingError, match="not a signal type"):
        next(mcap_io.read_signals(out, "/mcap_replay/markerless"))
    # LSL: the aligned skeleton (23 segments x 3) and the ECG (1 channel) reached an inlet
    aligned = consumer.infos["e2e:mcap_replay/aligned"]
    assert (aligned.type(), aligned.channel_count()) == ("MoCap", 69)
    assert (consumer.infos["e2e:polar_h10/ecg"].type(), consumer.infos["e2e:polar_h10/ecg"].channel_count()) == (
        "ECG",
        1,
    )
    assert len(consumer.samples["e2e:mcap_replay/aligned"]) > 100
    assert len(consumer.samples["e2e:polar_h10/ecg"]) > 73 * 5
    assert len(consumer.samples["e2e:transform"]) > 50
    assert all(len(x) == 69 for x in consumer.samples["e2e:mcap_replay/aligned"])
    # the aligned skeleton on LSL lies where the markerless one does (same world frame, cm level)
    last = np.array(consumer.samples["e2e:mcap_replay/aligned"][-1]).reshape(23, 3)
    *_, markerless = mcap_io.read_skeletons(out, "/mcap_replay/markerless")
    assert np.isfinite(last).all()
    assert np.linalg.norm(last[0] - markerless.position_of([0])[0]) < 0.25  # pelvis, ~33 ms apart
    # Foxglove: the skeleton scene and /tf were advertised and their messages arrived
    assert channels["/mcap_replay/markerless"]["schemaName"] == "foxglove.SceneUpdate"
    assert "/hdtfusion/alignment" in channels and len(data) >= 5
    assert channels["/mcap_replay/aligned"]["schemaName"] == "foxglove.SceneUpdate"


def test_an_item_the_session_cannot_handle_is_skipped_and_its_source_goes_on(tmp_path, caplog):
    """One bad item (a chunk whose values are text, a NaN stamp the recorder refuses) is logged,
    counted and skipped: the source is not restarted and every good item after it is recorded."""
    calls = {"n": 0}

    def chunk(k, values, stamp=None):
        t = 1000.0 + k if stamp is None else stamp
        payload = {"sensor": "x", "unit": "adc", "stamps": [t], "values": values, "sample_rate": 100.0}
        return live.Item("x", "signal", t, payload)

    async def rough(options):
        calls["n"] += 1
        for k in range(3):
            yield chunk(k, [k])
        yield chunk(3, ["not", "a number"])
        yield chunk(4, [4], stamp=math.nan)
        for k in range(5, 8):
            yield chunk(k, [k])

    live.register_source("rough", rough)
    out = tmp_path / "r.mcap"
    config = {"session": {"output": str(out)}, "sources": [{"kind": "rough"}]}

    async def main():
        async with live.Session(config) as s:
            await s.wait()
        return s

    with caplog.at_level(logging.WARNING):
        s = asyncio.run(asyncio.wait_for(main(), 60))
    st = s.stats["rough"]
    assert calls["n"] == 1 and st.restarts == 0 and st.skipped == 2
    assert sum("could not be handled" in r.getMessage() for r in caplog.records) == 2
    chunks = list(mcap_io.read_signals(out, "/rough/x"))
    assert [float(c["stamps"][0]) for c in chunks] == [1000.0, 1001.0, 1002.0, 1005.0, 1006.0, 1007.0]


def test_a_failing_source_is_restarted_while_the_others_go_on(tmp_path):
    calls = {"n": 0}

    async def flaky(options):
        calls["n"] += 1
        for k in range(5):
            await asyncio.sleep(0.01)
            yield live.Item(
                "x",
                "signal",
                1000.0 + k,
                {"sensor": "x", "unit": "adc", "stamps": [1000.0 + k], "values": [k], "sample_rate": 100.0},
            )
        raise RuntimeError("cable pulled")

    live.register_source("flaky", flaky)
    out = tmp_path / "f.mcap"
    config = {
        "session": {"output": str(out), "max_backoff": 0.1},
        "sources": [{"kind": "flaky"}, {"kind": "sim", "speed": 20.0, "duration_s": 20.0}],
    }

    async def main():
        async with live.Session(config) as s:
            await s.wait(duration=2.5)
        return s

    s = asyncio.run(asyncio.wait_for(main(), 60))
    assert calls["n"] >= 2 and s.stats["flaky"].restarts >= 1 and "cable pulled" in s.stats["flaky"].error
    assert s.steps > 50  # the simulator and the aligner kept going
    topics = {t.topic: t.count for t in mcap_io.topics(out)}
    assert topics["/flaky/x"] >= 10 and topics["/sim/markerless"] > 50


def test_live_command(tmp_path):
    from hdtfusion.app.cli import main

    cfg = tmp_path / "s.yaml"
    cfg.write_text(
        textwrap.dedent(f"""
        session: {{duration: 1.5, output: {tmp_path / "o.mcap"}, status: false}}
        aligner: lab_default
        sources:
          - {{kind: sim, speed: 20, duration_s: 30}}
    """)
    )
    assert main(["live", "--config", str(cfg)]) == 0
    assert {t.topic for t in mcap_io.topics(tmp_path / "o.mcap")} >= {"/sim/markerless", "/hdtfusion/alignment"}


def test_a_replay_too_fast_to_keep_up_with_says_so(tmp_path, capsys):
    """A burst: 40,000 frames within 40 ms of recorded time, replayed at 1x for a 1.5 s session. The
    session aligns what it takes (steps, not 0) and says how far behind its schedule it ended."""
    from hdtfusion.app.cli import main
    from hdtfusion.app.sim import ScenarioConfig, simulate

    s = simulate(ScenarioConfig(duration_s=20.0, seed=2, outage_s=0.0))
    n = 20_000
    k_r, k_i = np.arange(n) % s.markerless_stamps.size, np.arange(n) % s.inertial_stamps.size
    t = 1767254400.0 + 2e-6 * np.arange(n)
    rec = tmp_path / "burst.mcap"
    with mcap_io.Recorder(rec) as r:
        r.write_skeletons("/xsens/skeleton", t, "xsens", s.inertial_ids, s.inertial_positions[k_i], system="xsens")
        r.write_skeletons("/markerless/skeleton", t + 1e-6, "depth_camera_link", s.markerless_ids,
                          s.markerless_positions[k_r], s.markerless_confidences[k_r], system="kinect")  # fmt: skip
    cfg = tmp_path / "s.yaml"
    cfg.write_text(f"session: {{duration: 1.5, status: false}}\nsources:\n  - {{kind: mcap_replay, path: {rec}}}\n")
    assert main(["live", "--config", str(cfg)]) == 0
    out = capsys.readouterr().out
    steps = int(out.split(" alignment steps")[0].replace(",", ""))
    assert 100 < steps < n
    assert "s behind its schedule at the end: the session could not keep up" in out


def test_foxglove_server_on_loopback_sends_the_streams():
    """A WebSocket client on 127.0.0.1 sees the advertised channels and receives message data."""
    pytest.importorskip("websockets", reason="websockets (a dev dependency) is not installed")
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    config = {
        "session": {"status": False, "foxglove": {"host": "127.0.0.1", "port": 0}},
        "sources": [{"kind": "sim", "speed": 5.0, "duration_s": 30.0}],
    }

    async def main():
        async with live.Session(config) as s:
            return await _foxglove_client(s.sinks[0].port, ["/sim/markerless", "/tf"], 5)

    channels, data = asyncio.run(asyncio.wait_for(main(), 30))
    assert channels["/sim/markerless"]["schemaName"] == "foxglove.SceneUpdate"
    assert "/hdtfusion/alignment" in channels and "/tf" in channels
    assert len(data) >= 5


def test_the_shipped_foxglove_layout_names_the_topics_a_session_publishes():
    """The layout opens panels on topics a session with a workcell advertises; the JSON channels
    carry hdtfusion's schema names."""
    pytest.importorskip("websockets", reason="websockets (a dev dependency) is not installed")
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    import json as _json
    import re

    from hdtfusion.adapters.foxglove_live import LAYOUT, SCHEMAS

    config = {
        "session": {"status": False, "foxglove": {"host": "127.0.0.1", "port": 0}},
        "sources": [{"kind": "sim", "speed": 20.0, "duration_s": 120.0}],
        "workcell": _camera_cell().to_dict(),
    }

    async def main():
        async with live.Session(config) as s:
            return await _foxglove_client(s.sinks[0].port, ["/no/such/topic"], 1, seconds=12.0)

    channels, _ = asyncio.run(asyncio.wait_for(main(), 60))
    layout = _json.loads(LAYOUT.read_text())
    text = _json.dumps(layout["configById"])
    named = set(re.findall(r'"(/[a-z0-9_]+/[a-z0-9_]+)', text))
    assert named >= {"/hdtfusion/zones", "/hdtfusion/hrv", "/hdtfusion/workcell"}
    assert not named - set(channels), f"the layout names topics no session publishes: {named - set(channels)}"
    assert channels["/hdtfusion/ergonomics"]["schemaName"] == SCHEMAS["indicators"]
    assert channels["/hdtfusion/alignment"]["schemaName"] == SCHEMAS["diagnostics"]
    assert channels["/sim/ecg"]["schemaName"] == SCHEMAS["signal"]


def test_the_recording_layout_opens_what_align_and_live_recordings_hold(tmp_path):
    """Every topic the recording layout names is in a `live` recording or its `align` output, and each
    plotted `values[i]` is the indicator its label names in the recording's own messages."""
    import json as _json
    import re

    from hdtfusion.adapters.foxglove_live import RECORDING_LAYOUT
    from hdtfusion.adapters.mcap_io.reader import _decoded, _indicators_from

    from hdtfusion.app.align_job import align_recording

    rec, aligned = tmp_path / "live.mcap", tmp_path / "aligned.mcap"
    cfg = {"session": {"status": False, "output": str(rec), "duration": 4.0},
           "sources": [{"kind": "sim", "speed": 30.0, "duration_s": 120.0}]}  # fmt: skip

    async def main():
        async with live.Session(cfg) as s:
            await s.wait(duration=4.0)

    asyncio.run(asyncio.wait_for(main(), 60))
    align_recording(rec, aligned, progress=False, reference_topic="/sim/markerless", moving_topic="/sim/inertial",
                    replace=True)  # fmt: skip
    topics = {t.topic for t in mcap_io.topics(rec)} | {t.topic for t in mcap_io.topics(aligned)}
    layout = _json.loads(RECORDING_LAYOUT.read_text())
    named = set(re.findall(r'"(/[a-z0-9_]+/[a-z0-9_]+)', _json.dumps(layout["configById"])))
    assert named >= {"/hdtfusion/aligned_markers", "/hdtfusion/ergonomics", "/hdtfusion/hrv"}
    assert not named - topics, f"the layout names topics no recording holds: {named - topics}"
    for panel in layout["configById"].values():
        for p in panel.get("paths", []):
            m = re.fullmatch(r"(/[a-z0-9_/]+)\.values\[(\d+)\]", p["value"])
            if m is None:
                continue
            _, names = next(_decoded(rec, m[1], "indicators", lambda t, c, d, _ch: _indicators_from(t, c, d)))
            assert list(names)[int(m[2])] == p["label"], p


def test_an_ordinary_disconnect_is_not_an_error(caplog):
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    import logging

    from hdtfusion.adapters.foxglove_live import OrdinaryDisconnects

    lg = logging.getLogger("foxglove.websocket.server")
    lg.addFilter(OrdinaryDisconnects())
    with caplog.at_level(logging.INFO, logger="foxglove"):
        lg.error("Dropping client 127.0.0.1:50123: connection reset without closing handshake")
        lg.error("Failed to bind the port")
    levels = {r.getMessage()[:15]: r.levelname for r in caplog.records}
    assert levels == {"Dropping client": "INFO", "Failed to bind ": "ERROR"}


def test_foxglove_refuses_a_public_address_without_the_flag():
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    from hdtfusion.adapters.foxglove_live import FoxgloveSink

    with pytest.raises(hf.ConfigError, match="allow_remote"):
        FoxgloveSink("0.0.0.0", 0)


def test_an_overloaded_source_leaves_the_loop_live():
    """A simulator at 2000x real time delivers far more than the session can handle: the session still
    ends by its duration (not by the source running out), shows the lag, and a cancellation (Ctrl-C)
    is honoured with the sources stopped."""
    cfg = {"session": {"status": False}, "sources": [{"kind": "sim", "speed": 2000.0, "duration_s": 1200.0}]}

    async def run_for(duration):
        async with live.Session(cfg) as s:
            await until(lambda: _count(s, "sim/inertial") > 100)  # the simulator has computed its session
            await s.wait(duration=duration)
            return s, [t.done() for t in s._tasks], s.status_line()

    s, done, status = asyncio.run(run_for(3.0))
    assert done == [False]  # the duration ended it: the source still had 20 simulated minutes to give
    assert "lag" in status and s.stats["sim/inertial"].count > 100

    async def cancelled():
        task = asyncio.ensure_future(run_for(60.0))
        await asyncio.sleep(2.5)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await asyncio.wait_for(task, timeout=60.0)  # a loop that never yields would hang here

    asyncio.run(cancelled())


def test_numbers_and_booleans_of_a_session_file_are_checked():
    base = {"sources": [{"kind": "sim"}]}
    for session, key in (
        ({"max_backoff": 0}, "session.max_backoff"),
        ({"max_backoff": -5}, "session.max_backoff"),
        ({"status": "false"}, "session.status"),
        ({"foxglove": {"allow_remote": "false", "host": "0.0.0.0"}}, "session.foxglove.allow_remote"),
        ({"foxglove": {"port": 70000}}, "session.foxglove.port"),
    ):
        with pytest.raises(hf.ConfigError) as info:
            live.LiveConfig.from_dict({**base, "session": session})
        assert info.value.key == key, session


def test_the_ergonomics_monitor_publishes_steps_and_alerts_on_a_held_risky_posture():
    from hdtfusion.app.indicators import NAMES, ErgonomicsMonitor

    from .test_ergonomics import posture

    risky, safe = posture(trunk=70.0, arm=100.0, elbow=30.0), posture()
    mon = ErgonomicsMonitor(step_s=1.0, alert_after_s=10.0)
    items = []
    for k in range(60 * 15):  # 15 s at 60 Hz of a risky posture
        items += mon.push(hf.Skeleton(np.arange(1, 24), risky, 1000.0 + k / 60, "xsens"))
    steps = [i for i in items if i.kind == "indicators"]
    alerts = [i for i in items if i.kind == "marker"]
    assert len(steps) == 14 and steps[0].payload["names"] == list(NAMES)
    assert mon.last["rula_grand"] >= 5 and mon.last["trunk_flexion"] == pytest.approx(70.0, abs=1e-6)
    assert len(alerts) == 1 and "posture at risk" in alerts[0].payload["text"]
    assert alerts[0].stamp - 1000.0 == pytest.approx(10.0, abs=1.1)
    calm = ErgonomicsMonitor()
    out = []
    for k in range(60 * 15):
        out += calm.push(hf.Skeleton(np.arange(1, 24), safe, 1000.0 + k / 60, "xsens"))
    assert not [i for i in out if i.kind == "marker"] and calm.last["rula_grand"] < 5
    assert calm.push(hf.Skeleton(np.arange(32), np.zeros((32, 3)), 2000.0, "cam")) == []  # not inertial


def test_a_session_records_its_ergonomics_and_can_turn_them_off(tmp_path):
    for wellbeing, expected in ((None, True), (False, False)):
        out = tmp_path / f"w{expected}.mcap"
        session = {"output": str(out), "status": False}
        if wellbeing is not None:
            session["wellbeing"] = wellbeing
        cfg = {"session": session, "sources": [{"kind": "sim", "speed": 20.0, "duration_s": 60.0}]}

        async def main(cfg=cfg):
            async with live.Session(cfg) as s:
                await s.wait(duration=2.0)
            return s

        s = asyncio.run(main())
        topics = {t.topic for t in mcap_io.topics(out)}
        assert ("/hdtfusion/ergonomics" in topics) == expected
        if expected:
            cols = mcap_io.read_indicators(out, "/hdtfusion/ergonomics")
            assert cols["stamp"].size >= 5 and set(cols["rula_grand"]) <= set(range(1, 8))
            assert "ergonomics: RULA" in s.status_line()
    with pytest.raises(hf.ConfigError) as info:
        live.LiveConfig.from_dict({"session": {"wellbeing": {"step_s": 0}}, "sources": [{"kind": "sim"}]})
    assert info.value.key == "session.wellbeing.step_s"


def test_a_simulated_session_publishes_hrv_and_eda(tmp_path):
    out = tmp_path / "physio.mcap"
    cfg = {
        "session": {"output": str(out), "status": False, "wellbeing": {"physio_window_s": 20, "physio_step_s": 2}},
        "sources": [{"kind": "sim", "speed": 20.0, "duration_s": 60.0}],
    }

    async def main():
        async with live.Session(cfg) as s:  # until the simulated session (60 s at 20x) has ended
            await s.wait()
        return s

    s = asyncio.run(asyncio.wait_for(main(), 120))
    assert s.stats["sim/ecg"].count > 20 and s.stats["sim/rr"].count > 20 and s.stats["sim/ch1_eda"].count > 200
    hrv = mcap_io.read_indicators(out, "/hdtfusion/hrv")
    eda = mcap_io.read_indicators(out, "/hdtfusion/eda")
    assert {"heart_rate_bpm", "rmssd_ms", "sdnn_ms"} <= set(hrv) and {"tonic_uS", "scr_rate_per_min"} <= set(eda)
    assert hrv["stamp"].size >= 10 and np.all(np.diff(hrv["stamp"]) == pytest.approx(2.0))
    late = hrv["stamp"] > hrv["stamp"][0] + 20  # full windows
    assert np.all((hrv["heart_rate_bpm"][late] > 60) & (hrv["heart_rate_bpm"][late] < 100))
    assert np.all((hrv["rmssd_ms"][late] > 5) & (hrv["rmssd_ms"][late] < 80))
    assert np.all(hrv["quality"][late] >= 0.8)  # graded by the simulated strap's own ECG
    early = eda["stamp"] < eda["stamp"][0] + 0.9 * 20 - 2  # the first windows, not yet 90 % covered: NaN
    assert np.isnan(eda["tonic_uS"][early]).all()
    assert np.all((eda["tonic_uS"][~early] > 2) & (eda["tonic_uS"][~early] < 7))
    assert "hrv: HR" in s.status_line() and "eda: tonic" in s.status_line()
    # a 100-column terminal shows every indicator (stream rates go first; before, the line was cut at
    # 200 characters and padded to 200, and the scores fell off)
    line = s.status_line(width=99)
    assert len(line) <= 99 and len(s.status_line()) > 99
    for shown in ("RULA", "REBA", "HR", "RMSSD", "µS", "/min", "align", " cm"):
        assert shown in line, (shown, line)
    # without physiology from the simulator, no windows
    cfg["sources"][0]["physiology"] = False
    cfg["session"]["output"] = str(tmp_path / "none.mcap")
    s = asyncio.run(main())
    assert "/hdtfusion/hrv" not in {t.topic for t in mcap_io.topics(tmp_path / "none.mcap")}
    with pytest.raises(hf.ConfigError) as info:
        live.LiveConfig.from_dict({"session": {"wellbeing": {"physio_step_s": 90}}, "sources": [{"kind": "sim"}]})
    assert info.value.key == "session.wellbeing.physio_step_s"


def _camera_cell():
    from hdtfusion.app.sim import demo_workcell, workcell_in_camera
    from hdtfusion.workcell import Workcell, Zone

    world = demo_workcell("world")
    bench = Zone("bench 1", "restricted", [[-0.4, 0.45], [0.5, 0.45], [0.5, 1.0], [-0.4, 1.0]], height=(0.8, 2.0))
    return workcell_in_camera(Workcell((bench, *world.zones), frame="world", up=(0, 0, 1), floor=0.0))


def test_live_with_a_workcell_publishes_the_zone_and_alerts_on_intrusions(tmp_path, caplog):
    """Through the command line: a session file with a workcell (in the camera's frame, where the
    simulated worker reaches into a restricted zone at station 1) records /hdtfusion/workcell and
    an alert at the first frame of each intrusion."""
    import yaml

    from hdtfusion.app.cli import main

    out = tmp_path / "w.mcap"
    cfg = tmp_path / "s.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "session": {"duration": 4.0, "output": str(out), "status": False},
                "sources": [{"kind": "sim", "speed": 20, "duration_s": 120}],
                "workcell": _camera_cell().to_dict(),
            }
        )
    )
    assert main(["live", "--config", str(cfg)]) == 0
    cols = mcap_io.read_indicators(out, "/hdtfusion/workcell")
    assert {"zone", "dwell_s", "robot_distance_m", "intrusion", "zone_rula_high_share"} <= set(cols)
    zones = cols["zone"][cols["zone"] >= 0]
    assert zones.size >= 5 and set(zones.tolist()) == {1.0}  # station 1, the second zone listed
    assert np.all(np.diff(cols["dwell_s"][cols["zone"] == 1]) >= 0)  # the stay grows
    assert np.all(cols["robot_distance_m"][np.isfinite(cols["robot_distance_m"])] > 3)  # the cobot is 6 m away
    assert cols["intrusion"].max() == 1.0
    alerts = mcap_io.read_indicators(out, "/hdtfusion/alerts")
    assert alerts["stamp"].size >= 1 and set(alerts["zone"].tolist()) == {0.0}  # bench 1
    assert "workcell alert: intrusion into bench 1 (restricted)" in caplog.text


def test_a_workcell_mistake_in_a_session_file_names_its_key():
    with pytest.raises(hf.ConfigError) as info:
        live.LiveConfig.from_dict(
            {
                "sources": [{"kind": "sim"}],
                "workcell": {"zones": [{"name": "a", "kind": "station", "polygon": [[0, 0]]}]},
            }
        )
    assert info.value.key == "workcell.zones[0].polygon"


def test_the_foxglove_sink_draws_the_zones():
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    from hdtfusion.adapters.foxglove_live import FoxgloveSink

    from hdtfusion.app.workcell_live import WorkcellMonitor
    from hdtfusion.streams import Item

    monitor = WorkcellMonitor(_camera_cell())
    sink = FoxgloveSink("127.0.0.1", 0)
    try:
        scene = sink._zones(Item("zones", "scene", 1.0, {"frame_id": "depth_camera_link", "zones": monitor.prisms()}))
    finally:
        sink.close()
    data = scene.encode()
    assert all(f"zone-{z.name}".encode() in data for z in monitor.workcell.zones) and b"depth_camera_link" in data
    prisms = monitor.prisms()
    bench = prisms[0]
    height = (bench["top"] - bench["bottom"]) @ monitor.workcell.up
    np.testing.assert_allclose(height, 1.2)  # 0.8 to 2.0 m above the floor, along the camera's vertical


def test_the_live_ergonomics_equal_the_reports_step_for_step(tmp_path):
    """The monitor a live session runs on each arriving inertial skeleton gives, step for step, the
    rows of `hdtfusion wellbeing` on the same recording: the same steps, RULA and REBA scored with
    the stamps (muscle use, activity), the same medians; longer than its history, so that the
    trimming is exercised."""
    from hdtfusion.app.indicators import HISTORY_S, NAMES, ErgonomicsMonitor
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session
    from hdtfusion.app.wellbeing import ergonomics_of_recording

    duration = HISTORY_S + 45.0
    path = tmp_path / "s.mcap"
    write_session(
        path, simulate(ScenarioConfig(duration_s=duration, seed=5, outage_s=0)), progress=False, markers=False
    )
    table = ergonomics_of_recording(path, progress=False).table
    mon = ErgonomicsMonitor(step_s=1.0)
    items = []
    for s in sorted(mcap_io.read_skeletons(path, "/xsens/skeleton"), key=lambda s: s.stamp):
        items += mon.push(s)
    live = [i for i in items if i.kind == "indicators"]
    assert len(live) == table["stamp"].size - 1  # every step but the last, which no next frame closes
    for k, item in enumerate(live):
        row = dict(zip(item.payload["names"], item.payload["values"]))
        assert item.stamp == table["stamp"][k]
        for name in NAMES:
            assert row[name] == pytest.approx(float(table[name][k]), abs=1e-9, nan_ok=True), (k, name)


@pytest.mark.slow  # a replay at its own pace: 24 s
def test_a_replayed_recording_gives_the_reports_ergonomics(tmp_path):
    """The same recording through `hdtfusion live` (mcap_replay at 1x, its stamps mapped to the host
    clock) and through `wellbeing`: every column both publish is equal, step for step."""
    from hdtfusion.app.cli import main
    from hdtfusion.app.indicators import NAMES
    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session
    from hdtfusion.app.wellbeing import ergonomics_of_recording

    rec, out = tmp_path / "s.mcap", tmp_path / "live.mcap"
    write_session(rec, simulate(ScenarioConfig(duration_s=20.0, seed=6, outage_s=0)), progress=False, markers=False)
    cfg = tmp_path / "s.yaml"
    cfg.write_text(
        textwrap.dedent(f"""
        session: {{duration: 23.0, output: {out}, status: false}}
        sources:
          - {{kind: mcap_replay, path: {rec}, speed: 1.0}}
    """)
    )
    assert main(["live", "--config", str(cfg)]) == 0
    live_cols = mcap_io.read_indicators(out, "/hdtfusion/ergonomics")
    table = ergonomics_of_recording(rec, progress=False).table
    n = live_cols["stamp"].size
    assert n >= table["stamp"].size - 2  # all but the steps no later frame closes
    np.testing.assert_allclose(
        live_cols["stamp"] - live_cols["stamp"][0], table["stamp"][:n] - table["stamp"][0], atol=1e-6
    )
    for name in NAMES:
        np.testing.assert_allclose(live_cols[name], table[name][:n], atol=1e-9, err_msg=name)


def test_a_looping_replay_restarts_the_aligner_and_the_ergonomics_instead_of_failing():
    """Stamps that go back (a replay that loops, a tracker restarted) start the alignment and the
    ergonomics history again, and the session goes on; a frame a little out of order is dropped."""
    from hdtfusion.app.indicators import ErgonomicsMonitor
    from hdtfusion.app.sim import ScenarioConfig, simulate

    session = simulate(ScenarioConfig(duration_s=6.0, seed=4, outage_s=0))
    events = list(session.events())

    async def twice(options):
        for _ in range(2):  # the same recording again: its stamps start over
            for _, is_ref, s in events:
                yield _skeleton_item(is_ref, s)
                await asyncio.sleep(0)

    live.register_source("twice", twice)

    s = _run_session("twice")
    n_ref = sum(1 for _, is_ref, _ in events if is_ref)
    assert s.restarts == 1 and s.steps == 2 * n_ref and s.stats["twice"].restarts == 0
    assert s.ergonomics.restarts == 1
    mon = ErgonomicsMonitor()
    inertial = [sk for _, is_ref, sk in events if not is_ref]
    for sk in inertial[:30]:
        mon.push(sk)
    assert mon.push(inertial[10]) == [] and mon.out_of_order == 1 and mon.restarts == 0


def test_a_lagging_inertial_stream_gives_the_steps_of_the_whole_recording(monkeypatch):
    """Two topics, two queues: the inertial items may arrive a few hundred ms after the markerless
    ones of the same instant. The session holds each reference until the inertial stream reaches
    its stamp, so every step equals the one the aligner makes with the streams merged by stamp.
    (The session's clock stands still: no reference goes on the hold's timeout, however slow the
    machine.)"""
    from hdtfusion.app.sim import ScenarioConfig, simulate

    monkeypatch.setattr(live.Session, "clock", staticmethod(lambda: 0.0))

    session = simulate(ScenarioConfig(duration_s=8.0, seed=7, outage_s=0))
    events = list(session.events())
    refs = [s for _, is_ref, s in events if is_ref]
    movs = [s for _, is_ref, s in events if not is_ref]
    lag = 0.4  # seconds of stamps: the inertial stream that far behind

    async def lagging(options):
        k = 0
        for r in refs:
            while k < len(movs) and movs[k].stamp <= r.stamp - lag:
                yield live.Item("inertial", "skeleton", movs[k].stamp, movs[k], "moving")
                k += 1
            yield live.Item("markerless", "skeleton", r.stamp, r, "reference")
            await asyncio.sleep(0)
        for m in movs[k:]:
            yield live.Item("inertial", "skeleton", m.stamp, m, "moving")

    live.register_source("lagging", lagging)

    class Steps:
        def __init__(self):
            self.steps = []

        def write_item(self, source, item):
            pass

        def write_step(self, step, frame_id):
            self.steps.append(step)

        def close(self, ended="complete"):
            pass

    got = Steps()

    async def main():
        async with live.Session({"session": {"status": False}, "sources": [{"kind": "lagging"}]}, sink=got) as s:
            await s.wait(duration=20.0)

    asyncio.run(asyncio.wait_for(main(), 60))
    want = []
    merged = hf.SkeletonAligner(hf.AlignerConfig(), on_step=want.append)
    for _, is_ref, s in sorted(events, key=lambda e: (e[2].stamp, not e[1])):
        (merged.push_reference if is_ref else merged.push_moving)(s)
    merged.flush()
    assert len(got.steps) == len(want) == len(refs)
    for a, b in zip(got.steps, want):
        assert a.stamp == b.stamp and a.skipped == b.skipped
        np.testing.assert_allclose(a.transform.matrix, b.transform.matrix, atol=1e-12)


def _skeleton_item(is_ref: bool, s) -> live.Item:
    return live.Item(
        "markerless" if is_ref else "inertial", "skeleton", s.stamp, s, "reference" if is_ref else "moving"
    )


def _run_session(kind: str) -> live.Session:
    """A session of one registered source ``kind``, run until the source ends."""

    async def main():
        async with live.Session({"session": {"status": False}, "sources": [{"kind": kind}]}) as s:
            await s.wait(duration=30.0)
        return s

    return asyncio.run(asyncio.wait_for(main(), 60))


def test_references_that_the_stalled_inertial_stream_never_reaches_go_after_the_hold_and_are_counted(monkeypatch):
    """The inertial stream stops: each later reference waits ``HOLD_S`` on the session's clock, is
    then aligned with what has come, and counts in ``Session.unwaited``; the last ones, at the end
    of the sources, go without waiting and are not counted. The clock is the test's: it moves on
    by more than the hold before each reference, whatever the machine's pace."""
    from hdtfusion.app.sim import ScenarioConfig, simulate

    now = [0.0]
    monkeypatch.setattr(live.Session, "clock", staticmethod(lambda: now[0]))
    events = list(simulate(ScenarioConfig(duration_s=4.0, seed=7, outage_s=0)).events())
    cut = events[len(events) // 2][2].stamp
    tail = [s for _, is_ref, s in events if is_ref and s.stamp > cut]

    async def stalling(options):
        for _, is_ref, s in events:
            if s.stamp <= cut:
                yield _skeleton_item(is_ref, s)
        for r in tail:
            now[0] += 2 * live.Session.HOLD_S
            yield live.Item("markerless", "skeleton", r.stamp, r, "reference")

    live.register_source("stalling", stalling)

    s = _run_session("stalling")
    n_refs = sum(1 for _, is_ref, _ in events if is_ref)
    assert len(tail) > 10 and s.steps == n_refs
    assert s.unwaited == len(tail) - 1  # each one released by the next's arrival; the last by the end


def _rr_chunk(t, rr=1.0):
    return live.Item(
        "rr", "signal", t, {"sensor": "rr", "unit": "s", "stamps": [t], "values": [rr], "sample_rate": 0.0}
    )


def test_one_rr_chunk_stamped_a_day_ahead_is_an_outlier_not_the_new_clock(tmp_path, caplog):
    """One RR chunk stamped 22 h ahead (under max_jump_s) stopped HRV: the next 480 chunks were
    skipped as "going back in time". Now it is dropped and counted, the windows go on, and the
    recording's time range stays the session's."""
    t0 = 1.7e9

    async def wobbly(options):
        for k in range(120):
            yield _rr_chunk(t0 + k)
            if k == 40:
                yield _rr_chunk(t0 + k + 22 * 3600.0)
            await asyncio.sleep(0)

    live.register_source("wobbly", wobbly)
    out = tmp_path / "w.mcap"
    cfg = {
        "session": {"output": str(out), "status": False, "wellbeing": {"physio_window_s": 20, "physio_step_s": 2}},
        "sources": [{"kind": "wobbly"}],
    }

    async def main():
        async with live.Session(cfg) as s:
            await s.wait()
        return s

    with caplog.at_level(logging.WARNING):
        s = asyncio.run(asyncio.wait_for(main(), 60))
    assert s.stats["wobbly/rr"].outliers == 1 and s.stats["wobbly/rr"].count == 120
    assert "wobbly/rr outliers 1" in s.status_line()
    assert not [r for r in caplog.records if "back in time" in r.getMessage()]
    hrv = mcap_io.read_indicators(out, "/hdtfusion/hrv")
    assert hrv["stamp"].max() == pytest.approx(t0 + 118.0) and hrv["stamp"].size == 59  # every 2 s to the end
    stamps = [float(c["stamps"][0]) for c in mcap_io.read_signals(out, "/wobbly/rr")]
    assert stamps == [t0 + k for k in range(120)]


def test_a_clock_that_really_jumped_is_followed_after_two_items():
    """A device whose clock was set: the items after the jump agree with it, so it is followed (not
    dropped), and the items wait for at most two of their stream."""
    t0 = 1.7e9

    async def jumped(options):
        for k in range(30):
            yield _rr_chunk(t0 + k if k < 10 else t0 + 50_000.0 + k)

    live.register_source("jumped", jumped)

    async def main():
        async with live.Session({"session": {"status": False}, "sources": [{"kind": "jumped"}]}) as s:
            await s.wait()
        return s

    s = asyncio.run(asyncio.wait_for(main(), 60))
    assert s.stats["jumped/rr"].count == 30 and s.stats["jumped/rr"].outliers == 0
    assert s.stats["jumped/rr"].last == t0 + 50_029.0


def test_skeletons_stamped_in_2038_never_restart_the_aligner(tmp_path):
    """Over DDS every skeleton stamped in 2038 made the next real one restart the aligner and the
    ergonomics ("the reference stamps went back 380229242 s"), and the recording ran to 2038."""
    from hdtfusion.app.live.plugins import source_factory

    sim = source_factory("sim", "sim")

    async def hostile(options):
        k = 0
        async for item in sim({"speed": 20.0, "duration_s": 20.0, "physiology": False, "name": "sim"}):
            yield item
            if item.kind == "skeleton":
                k += 1
                if k % 7 == 0:  # now and then one stamped 2^31 s
                    p = item.payload
                    late = hf.Skeleton(p.ids, p.positions, 2.0**31, p.frame_id, p.confidences, system=p.system)
                    yield live.Item(item.stream, item.kind, 2.0**31, late, item.role)

    live.register_source("hostile", hostile)
    out = tmp_path / "h.mcap"

    async def main():
        cfg = {"session": {"output": str(out), "status": False}, "sources": [{"kind": "hostile"}]}
        async with live.Session(cfg) as s:
            await s.wait()
        return s

    s = asyncio.run(asyncio.wait_for(main(), 120))
    assert s.restarts == 0 and s.steps > 100
    assert s.stats["hostile/markerless"].outliers > 10 and s.stats["hostile/inertial"].outliers > 10
    assert s.ergonomics.restarts == 0
    assert max(t.end for t in mcap_io.topics(out)) < 2.0**31


def test_a_replay_leaves_out_a_frame_stamped_far_ahead_instead_of_sleeping_until_it(tmp_path, caplog):
    """One inertial frame stamped +1e6 s made mcap_replay sleep until then: 600 of 1,200 frames were
    never played, nothing was logged, and the recording said complete."""
    rec = tmp_path / "r.mcap"
    rng = np.random.default_rng(3)
    with mcap_io.Recorder(rec) as w:
        for k in range(200):
            t = 1000.0 + k / 30
            w.write_skeleton("/markerless/skeleton", hf.Skeleton(np.arange(32), rng.normal(size=(32, 3)), t, "camera"))
            w.write_skeleton("/xsens/skeleton", hf.Skeleton(np.arange(1, 24), rng.normal(size=(23, 3)), t, "xsens"))
            if k == 100:
                late = hf.Skeleton(np.arange(1, 24), rng.normal(size=(23, 3)), t + 1e6, "xsens")
                w.write_skeleton("/xsens/skeleton", late)
    cfg = {"session": {"status": False}, "sources": [{"kind": "mcap_replay", "path": str(rec), "speed": 10.0}]}

    async def main():
        async with live.Session(cfg) as s:
            await s.wait()
        return s

    with caplog.at_level(logging.WARNING):
        s = asyncio.run(asyncio.wait_for(main(), 60))
    assert s.stats["mcap_replay/inertial"].count == 200 and s.stats["mcap_replay/markerless"].count == 200
    assert s.ended == "complete"
    assert any("1 frame(s) of /xsens/skeleton stamped out of line left out" in r.getMessage() for r in caplog.records)


def test_the_status_line_never_cuts_a_word_and_says_what_is_not_known_yet(monkeypatch):
    """At 100 columns the line was exactly 100 characters, cut mid-word (``... | alig``), and showed
    ``nan`` for HR, RMSSD and EDA for the first minute."""
    cfg = {
        "session": {"status": False, "wellbeing": {"physio_window_s": 60, "physio_step_s": 2}},
        "sources": [{"kind": "sim", "speed": 10.0, "duration_s": 30.0}],
    }

    async def main():
        async with live.Session(cfg) as s:
            await s.wait()
            return s, s.status_line()

    s, full = asyncio.run(asyncio.wait_for(main(), 120))
    assert "nan" not in full and "HR --" in full and "warming up" in full, full
    monkeypatch.setattr(time, "time", lambda: s._last_ref_host + 0.5)  # "camera 0.5 s ago" in every form
    words = {
        w
        for short in (False, True)
        for streams in s._stream_parts()
        for w in " | ".join([*streams, *s._indicator_parts(short)]).split()
    }
    for width in range(8, len(full) + 1, 3):
        line = s.status_line(width)
        assert len(line) <= width, (width, line)
        assert set(line.removesuffix(" …").split()) <= words, (width, line)  # no word cut


def test_a_status_line_to_a_file_is_plain_lines(tmp_path):
    """With stderr redirected, the ``\\r\\x1b[K`` rewrites went to the file."""
    import subprocess
    import sys

    cfg = tmp_path / "s.yaml"
    cfg.write_text("session: {duration: 2, status: true}\nsources:\n  - {kind: sim, speed: 20, duration_s: 30}\n")
    with open(tmp_path / "err.txt", "w") as err:
        proc = subprocess.run(
            [sys.executable, "-m", "hdtfusion", "live", "--config", str(cfg)], stderr=err, stdout=subprocess.PIPE,
            timeout=120,
        )  # fmt: skip
    assert proc.returncode == 0
    text = (tmp_path / "err.txt").read_text()
    assert "\r" not in text and "\x1b[" not in text
    assert any("align" in ln and " | " in ln for ln in text.splitlines()), text


def test_a_workcell_in_a_frame_no_skeleton_is_in_is_refused_before_the_session_starts(tmp_path, capsys):
    """With ``frame: world`` and no such frame the session started, logged an ERROR over the status
    line and ran on without a workcell, exit 0."""
    from hdtfusion.app.cli import main

    zone = "{name: a, kind: station, polygon: [[0, 0], [1, 0], [1, 1]]}"
    out = tmp_path / "o.mcap"
    cfg = tmp_path / "s.yaml"
    cfg.write_text(
        f"session: {{duration: 2, status: false, output: {out}}}\nsources:\n  - {{kind: sim, speed: 20}}\n"
        f"workcell: {{frame: world, zones: [{zone}]}}\n"
    )
    assert main(["live", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "the zones are in frame 'world'" in err and "workcell.frame" in err and err.count("\n") == 1, err
    assert not out.exists() and not list(tmp_path.glob("*.partial*"))
    rec = tmp_path / "r.mcap"
    with mcap_io.Recorder(rec) as w:
        for k in range(3):
            w.write_skeleton("/markerless/skeleton", hf.Skeleton(np.arange(32), np.zeros((32, 3)), 1.0 + k, "cam_x"))
            w.write_skeleton("/xsens/skeleton", hf.Skeleton(np.arange(1, 24), np.zeros((23, 3)), 1.0 + k, "xsens"))
    ok = {"sources": [{"kind": "mcap_replay", "path": str(rec)}], "workcell": {"frame": "cam_x", "zones": [
        {"name": "a", "kind": "station", "polygon": [[0, 0], [1, 0], [1, 1]]}]}}  # fmt: skip
    assert live.LiveConfig.from_dict(ok).workcell.frame == "cam_x"  # the replayed skeletons' frame


def test_the_foxglove_sink_rounds_stamps_as_the_recordings_do():
    """The sink truncated seconds to nanoseconds where the MCAP messages round (one rule now)."""
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    import foxglove.messages as m
    from hdtfusion.adapters.foxglove_live import _timestamp
    from hdtfusion.adapters.mcap_io.messages import stamp_to_ros

    rng = np.random.default_rng(9)
    stamps = [1767254400.0 + float(x) for x in rng.uniform(0, 1, 200)] + [1.9999999999, 5.0000000004]
    for t in stamps:
        ts = _timestamp(m, t)
        assert (ts.sec, ts.nsec) == stamp_to_ros(t)
    assert (_timestamp(m, 1.9999999999).sec, _timestamp(m, 1.9999999999).nsec) == (2, 0)  # truncation: (1, 999999999)


def test_a_session_publishes_the_relative_heart_rate_when_it_knows_the_maximum(tmp_path):
    """#41: %HRR per window on /hdtfusion/hrv (``session.wellbeing.hr_rest``, ``hr_max`` or ``age``),
    by the formula; without a maximal heart rate there is no such column."""
    out = tmp_path / "hrr.mcap"
    wb = {"physio_window_s": 20, "physio_step_s": 2, "hr_rest": 55, "age": 30}
    cfg = {"session": {"output": str(out), "status": False, "wellbeing": wb},
           "sources": [{"kind": "sim", "speed": 20.0, "duration_s": 60.0}]}  # fmt: skip

    async def main():
        async with live.Session(cfg) as s:
            await s.wait()
        return s

    s = asyncio.run(asyncio.wait_for(main(), 120))
    hrv = mcap_io.read_indicators(out, "/hdtfusion/hrv")
    known = np.isfinite(hrv["heart_rate_bpm"])
    assert known.sum() > 5
    np.testing.assert_allclose(hrv["hrr_pct"][known], 100 * (hrv["heart_rate_bpm"][known] - 55) / (187 - 55))
    assert "hrr_pct" in s.physiology.last["hrv"]
    with pytest.raises(hf.ConfigError, match="hr_max"):
        live.LiveConfig.from_dict({**cfg, "session": {"wellbeing": {"hr_rest": 90, "hr_max": 80}}})


def test_the_live_resting_heart_rate_is_the_recordings_rule():
    """The live resting rate (the session so far) and a recording's are one rule: fed the same heart
    rates, RestingHeartRate ends where resting_heart_rate says."""
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 1800.0, 5.0)
    hr = 75 + 8 * np.sin(t / 300) + rng.normal(0, 1, t.size)
    rest = hf.physio.RestingHeartRate()
    seen = [rest.push(a, b) for a, b in zip(t, hr)]
    assert seen[-1] == hf.physio.resting_heart_rate(hr, t)
    assert np.isnan(seen[: int(300 / 5)]).all() and np.isfinite(seen[-1])  # NaN for its first 5 minutes
    later = np.array(seen[61:])
    assert (np.diff(later) <= 0).all()  # the lowest so far never rises
