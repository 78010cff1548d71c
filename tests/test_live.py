"""Live sessions: configuration checks, sources together, recording, a failing source."""

import asyncio
import json
import textwrap

import numpy as np
import pytest

import hdtfusion as hf
from hdtfusion import live

from .fake_polar import FakeH10, find
from .test_plux import FAKE_PLUX

mcap_io = pytest.importorskip("hdtfusion.adapters.mcap_io", reason="the [mcap] extra is not installed")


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


def test_session_runs_replay_polar_and_plux_into_one_recording(tmp_path, monkeypatch):
    from hdtfusion.sim import ScenarioConfig, simulate

    sim = simulate(ScenarioConfig(duration_s=30.0, seed=3, outage_s=0))
    rec = tmp_path / "rec.mcap"
    mcap_io.write_session(rec, sim, progress=False, markers=False)
    api = tmp_path / "plux-api"
    api.mkdir()
    (api / "plux.py").write_text(FAKE_PLUX)
    monkeypatch.setenv("FAKE_PLUX_SCRIPT", json.dumps({"samples": 100_000}))
    out = tmp_path / "live.mcap"
    config = {
        "session": {"output": str(out), "status": False},
        "sources": [
            {"kind": "mcap_replay", "path": str(rec), "speed": 10.0},
            {
                "kind": "polar_h10",
                "address": "A0:9E:1A:00:00:01",
                "ecg": True,
                "hr": True,
                "timeout": 2.0,
                "client_factory": FakeH10(frames=200),
                "device_finder": find,
            },
            {"kind": "plux", "address": "BTH00:07:80:4D:2E:76", "channels": {1: "eda"}, "api_path": str(api)},
        ],
    }

    async def main():
        async with live.Session(config) as s:
            await s.wait(duration=2.0)
        return s

    s = asyncio.run(asyncio.wait_for(main(), 60))
    assert s.steps > 100
    assert s.stats["mcap_replay/markerless"].count > 100 and s.stats["polar_h10/ecg"].count > 5
    assert s.stats["plux/ch1_eda"].count > 5
    assert s.status_line().count("Hz") >= 4
    topics = {t.topic: t for t in mcap_io.topics(out)}
    for topic in (
        "/mcap_replay/markerless",
        "/mcap_replay/inertial",
        "/polar_h10/ecg",
        "/polar_h10/hr",
        "/plux/ch1_eda",
        "/hdtfusion/alignment",
        "/tf",
    ):
        assert topics[topic].count > 0, topic
    # one host clock: every stream's log times increase and lie within the session
    times = {}
    for _, ch, msg in mcap_io.iter_raw(out):
        times.setdefault(ch.topic, []).append(msg.log_time)
    for topic, ts in times.items():
        assert np.all(np.diff(ts) >= 0), topic
    # (the fake devices deliver faster than real time, so their clock-mapped stamps run ahead;
    # the replay is paced in host time)
    real_time = [v for k, v in times.items() if k.startswith(("/mcap_replay", "/hdtfusion", "/tf"))]
    span = (max(max(v) for v in real_time) - min(min(v) for v in real_time)) / 1e9
    assert span < 10.0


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
    from hdtfusion.cli import main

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


def test_foxglove_server_on_loopback_sends_the_streams():
    """A WebSocket client on 127.0.0.1 sees the advertised channels and receives message data."""
    websockets = pytest.importorskip("websockets", reason="websockets (a dev dependency) is not installed")
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    import json as _json

    config = {
        "session": {"status": False, "foxglove": {"host": "127.0.0.1", "port": 0}},
        "sources": [{"kind": "sim", "speed": 5.0, "duration_s": 30.0}],
    }

    async def main():
        async with live.Session(config) as s:
            port = s.sinks[0].port
            async with websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
            ) as ws:
                channels, data = {}, []
                deadline = asyncio.get_running_loop().time() + 10
                subscribed = False
                while asyncio.get_running_loop().time() < deadline and len(data) < 5:
                    try:
                        msg = await asyncio.wait_for(ws.recv(), 1.0)
                    except asyncio.TimeoutError:
                        continue
                    if isinstance(msg, str):
                        body = _json.loads(msg)
                        if body.get("op") == "advertise":
                            channels.update({c["topic"]: c for c in body["channels"]})
                        if not subscribed and "/sim/markerless" in channels and "/tf" in channels:
                            subs = [
                                {"id": k + 1, "channelId": channels[t]["id"]}
                                for k, t in enumerate(["/sim/markerless", "/tf"])
                            ]
                            await ws.send(_json.dumps({"op": "subscribe", "subscriptions": subs}))
                            subscribed = True
                    elif msg and msg[0] == 1:  # message data: opcode, subscription id, log time, payload
                        data.append(msg)
        return channels, data

    channels, data = asyncio.run(asyncio.wait_for(main(), 30))
    assert channels["/sim/markerless"]["schemaName"] == "foxglove.SceneUpdate"
    assert "/hdtfusion/alignment" in channels and "/tf" in channels
    assert len(data) >= 5


def test_foxglove_refuses_a_public_address_without_the_flag():
    pytest.importorskip("foxglove", reason="the [foxglove] extra is not installed")
    from hdtfusion.adapters.foxglove_live import FoxgloveSink

    with pytest.raises(hf.ConfigError, match="allow_remote"):
        FoxgloveSink("0.0.0.0", 0)
