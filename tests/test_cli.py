"""The command line as a user runs it: outputs never clobbered or faked, honest exit codes and
messages, one default configuration, the drift line."""

import hashlib
import itertools
import json
import math

import numpy as np
import pytest

import hdtfusion as hf

pytest.importorskip("zstandard", reason="the [mcap] extra is not installed")
from hdtfusion.adapters import mcap_io

from hdtfusion.app.cli import main
from hdtfusion.app.sim import ScenarioConfig, simulate
from hdtfusion.app.sim.record import PHYSIOLOGY_TOPICS, write_session


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A 60 s simulated session as an MCAP recording (read-only for the tests)."""
    path = tmp_path_factory.mktemp("rec") / "session.mcap"
    write_session(path, simulate(ScenarioConfig(duration_s=60.0, seed=1, outage_s=0)), progress=False)
    return path


@pytest.fixture(scope="module")
def aligned(recording, tmp_path_factory):
    out = tmp_path_factory.mktemp("aligned") / "aligned.mcap"
    assert main(["align", str(recording), "-o", str(out), "-q"]) == 0
    return out


def _counts(path) -> dict:
    return {t.topic: t.count for t in mcap_io.topics(path, time_ranges=False)}


def test_align_refuses_an_existing_output_and_leaves_it_byte_identical(recording, tmp_path, capsys):
    out = tmp_path / "precious.mcap"
    out.write_bytes(recording.read_bytes())
    before = _digest(out)
    assert main(["align", str(recording), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "exists; pass --force" in err and err.count("\n") == 1
    assert _digest(out) == before
    assert not list(tmp_path.glob("*.partial*"))


def test_align_with_force_replaces_the_output_only_when_complete(recording, tmp_path, capsys):
    out = tmp_path / "out.mcap"
    out.write_bytes(b"old")
    assert main(["align", str(recording), "-o", str(out), "-q", "--force"]) == 0
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert mcap_io.recording_status(out)["ended"] == "complete"
    assert not list(tmp_path.glob("*.partial*"))
    text = capsys.readouterr().out
    assert text.splitlines()[0] == "aligner: lab default (flip detection on, max_rotation π, pairing nearest)"


def test_interrupted_align_keeps_a_partial_file_that_says_so(recording, tmp_path, capsys, monkeypatch):
    real = mcap_io.iter_raw

    def interrupted(path, *args, **kwargs):
        for k, record in enumerate(real(path, *args, **kwargs)):
            if k == 3000:
                raise KeyboardInterrupt
            yield record

    monkeypatch.setattr(mcap_io, "iter_raw", interrupted)
    out = tmp_path / "out.mcap"
    assert main(["align", str(recording), "-o", str(out), "-q"]) == 130
    partial = tmp_path / "out.partial.mcap"
    assert f"the part aligned so far is in {partial}" in capsys.readouterr().err
    assert not out.exists()
    assert mcap_io.recording_status(partial)["ended"] == "interrupted"
    assert 0 < _counts(partial)["/xsens/skeleton"] < _counts(recording)["/xsens/skeleton"]
    monkeypatch.setattr(mcap_io, "iter_raw", real)
    assert main(["info", str(partial)]) == 0
    assert "holds only part of its session: it ended interrupted" in capsys.readouterr().out
    # a second interrupted run never overwrites the first partial file
    monkeypatch.setattr(mcap_io, "iter_raw", interrupted)
    assert main(["align", str(recording), "-o", str(out), "-q"]) == 130
    assert (tmp_path / "out.partial-2.mcap").exists() and mcap_io.recording_status(partial)["ended"] == "interrupted"


def test_aligning_an_aligned_file_refuses_or_replaces_never_stacks(aligned, tmp_path, capsys):
    again = tmp_path / "again.mcap"
    assert main(["align", str(aligned), "-o", str(again), "-q"]) == 2
    err = capsys.readouterr().err
    assert "already holds an alignment (/hdtfusion/aligned_markers, /hdtfusion/aligned_skeleton" in err
    assert "pass --force to replace it" in err and "replace=True" not in err  # the command's words, not the API's
    assert not again.exists()
    assert main(["align", str(aligned), "-o", str(again), "-q", "--force"]) == 0
    first, second = _counts(aligned), _counts(again)
    assert second == first  # the same topics with the same counts: /tf and /hdtfusion/* replaced, not added
    steps = list(mcap_io.iter_transforms(again, ("/tf",)))
    assert len(steps) == first["/tf"]


def test_align_with_force_keeps_a_live_sessions_indicators(aligned, tmp_path):
    """A live recording holds the session's indicators beside its alignment: --force replaces the
    alignment and copies the indicators as they are (before, they were dropped)."""
    live = tmp_path / "live.mcap"
    with mcap_io.Recorder(live) as rec:
        for schema, ch, msg in mcap_io.iter_raw(aligned):
            rec.copy(schema, ch, msg)
        for k in range(5):
            rec.write_indicators("/hdtfusion/ergonomics", 1.0 + k, ["rula_grand"], [3.0])
            rec.write_indicators("/hdtfusion/hrv", 1.0 + k, ["rmssd_ms"], [40.0])
    out = tmp_path / "again.mcap"
    assert main(["align", str(live), "-o", str(out), "-q", "--force"]) == 0
    counts = _counts(out)
    assert counts["/hdtfusion/ergonomics"] == 5 and counts["/hdtfusion/hrv"] == 5
    assert counts["/hdtfusion/alignment"] == _counts(aligned)["/hdtfusion/alignment"]  # replaced, not stacked


def test_swapped_topics_are_refused_before_the_output_is_opened(recording, tmp_path, capsys):
    out = tmp_path / "out.mcap"
    argv = ["align", str(recording), "-o", str(out), "-q"]
    assert main([*argv, "--reference-topic", "/xsens/skeleton", "--moving-topic", "/markerless/skeleton"]) == 2
    err = capsys.readouterr().err
    assert "carries Xsens MVN joints" in err and "swapped" in err
    assert not list(tmp_path.iterdir())


def test_a_recording_with_nothing_to_align_fails(tmp_path, capsys):
    rng = np.random.default_rng(0)
    src = tmp_path / "apart.mcap"
    with mcap_io.Recorder(src) as rec:  # the two streams never overlap in time: nothing can be paired
        for k in range(30):
            rec.write_skeleton("/k", hf.Skeleton(np.arange(32), rng.normal(size=(32, 3)), 100.0 + k / 30, "cam"))
            rec.write_skeleton("/x", hf.Skeleton(np.arange(1, 24), rng.normal(size=(23, 3)), 500.0 + k / 60, "xsens"))
    out = tmp_path / "out.mcap"
    assert main(["align", str(src), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "no frame of" in err and "could be aligned" in err
    assert not out.exists() and not list(tmp_path.glob("*.partial*"))


@pytest.mark.parametrize(("content", "says"), [(b"", "is empty"), (b"hello\n", "is not an MCAP recording")])
def test_a_file_that_is_not_mcap_gets_one_clear_line(tmp_path, capsys, content, says):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    for argv in (["info", str(path)], ["align", str(path), "-o", str(tmp_path / "o.mcap")]):
        assert main(argv) == 2
        captured = capsys.readouterr()
        lines = [line for line in captured.err.splitlines() if line.strip()]
        assert len(lines) == 1 and says in lines[0], captured.err
        assert "Warning" not in captured.err and ".py" not in captured.err and "--reference-topic" not in captured.err
    assert not (tmp_path / "o.mcap").exists()


def test_non_positive_durations_are_refused(tmp_path, capsys):
    for argv in (
        ["live", "--config", "x.yaml", "--duration", "-5"],
        ["live", "--config", "x.yaml", "--duration", "0"],
        ["demo", "--duration", "-1"],
        ["polar", "record", "A0:9E:1A:00:00:01", "-o", "x.mcap", "--duration", "nan"],
    ):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
        assert "expected a number of seconds" in capsys.readouterr().err


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"hdtfusion {hf.__version__}"


def test_a_typo_inside_a_source_is_refused_with_its_key_path(tmp_path, capsys):
    cfg = tmp_path / "session.yaml"
    cfg.write_text("session: {output: live.mcap, status: false}\nsources:\n  - {kind: sim, sped: 1.0}\n")
    assert main(["live", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "sources[0].sped" in err and str(cfg) in err
    assert not list(tmp_path.glob("*.mcap"))


def test_live_refuses_an_existing_recording_and_renames_a_complete_one(tmp_path, capsys):
    cfg = tmp_path / "session.yaml"
    out = tmp_path / "live.mcap"
    cfg.write_text(
        f"session: {{output: {out}, status: false}}\nsources:\n  - {{kind: sim, speed: 50, duration_s: 20}}\n"
    )
    out.write_bytes(b"precious")
    assert main(["live", "--config", str(cfg)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err and out.read_bytes() == b"precious"
    assert main(["live", "--config", str(cfg), "--force"]) == 0
    captured = capsys.readouterr()
    assert f"recording to {tmp_path / 'live.partial.mcap'}" in captured.err
    assert mcap_io.recording_status(out)["ended"] == "complete"
    assert _counts(out)["/sim/markerless"] > 0 and not list(tmp_path.glob("*.partial*"))


def test_one_default_configuration(tmp_path):
    assert hf.AlignerConfig() == hf.AlignerConfig.lab_default()
    assert hf.AlignerConfig().detect_flips and hf.AlignerConfig().max_rotation == pytest.approx(math.pi)
    assert not hf.AlignerConfig.original().detect_flips and hf.AlignerConfig.original().pairing == "latest"
    assert hf.SkeletonAligner().config == hf.AlignerConfig()
    path = tmp_path / "one_key.yaml"
    path.write_text("weight: 0.9\n")
    cfg = hf.AlignerConfig.from_yaml(path)
    assert cfg == hf.AlignerConfig(weight=0.9)  # the key it names, the lab default for the rest
    assert cfg.describe() == "lab default with weight=0.9"


def test_the_demo_prints_its_configuration(tmp_path, capsys):
    argv = ["demo", "--duration", "20", "--out", str(tmp_path / "d"), "--no-plots"]
    assert main(argv) == 0
    assert "aligner: lab default with min_confidence=2.0" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 3, 4])
def test_drift_line_is_robust_and_near_the_simulated_drift(tmp_path, capsys, seed):
    """The README's example: `demo --duration 300 --mcap`, then `align`; the first estimates (one
    is far off) must not carry the drift estimate away."""
    rec, out = tmp_path / "s.mcap", tmp_path / "a.mcap"
    argv = ["demo", "--duration", "300", "--seed", str(seed), "--out", str(tmp_path / "d"), "--no-plots", "--json"]
    assert main([*argv, "--mcap", str(rec)]) == 0
    metrics = json.loads(capsys.readouterr().out)["drift"]
    simulated = metrics["simulated_translation_rate_mm_s"]
    assert metrics["translation_rate_mm_s"] == pytest.approx(simulated, rel=0.25)
    assert main(["align", str(rec), "-o", str(out), "-q"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("drift estimate:"))
    measured = float(line.split()[2])
    assert measured == pytest.approx(simulated, rel=0.25), (measured, simulated)


@pytest.mark.parametrize(
    ("sig", "duration", "rc", "ended"),
    [
        ("SIGINT", "60", 130, "interrupted by the user"),
        ("SIGTERM", None, 0, "stopped by SIGTERM"),
        ("SIGHUP", None, 0, "stopped by SIGHUP"),
    ],
)
def test_a_stopped_live_session_keeps_its_recording_and_says_how_it_ended(tmp_path, sig, duration, rc, ended):
    """Ctrl-C before the session's duration: partial name, exit 130. A signal with no duration set:
    the way such a session ends, so the recording is complete under its own name."""
    import signal
    import subprocess
    import sys
    import time

    cfg = tmp_path / "s.yaml"
    out = tmp_path / "live.mcap"
    cfg.write_text(
        f"session: {{output: {out}, status: false}}\nsources:\n  - {{kind: sim, speed: 2, duration_s: 600}}\n"
    )
    argv = [sys.executable, "-m", "hdtfusion", "live", "--config", str(cfg)]
    proc = subprocess.Popen(
        argv + (["--duration", duration] if duration else []), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 30
    partial = tmp_path / "live.partial.mcap"
    while not partial.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    # the simulator first computes its session (about 1.5 s), then streams: wait for flushed data
    start = partial.stat().st_size
    while partial.stat().st_size < start + 20_000 and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == rc, err[-2000:]
    kept = partial if rc == 130 else out
    assert [p.name for p in tmp_path.glob("*.mcap")] == [kept.name]
    assert mcap_io.recording_status(kept)["ended"] == ended
    assert _counts(kept)["/sim/inertial"] > 0


def test_demo_refuses_an_existing_mcap_before_it_simulates(tmp_path, capsys):
    rec = tmp_path / "demo.mcap"
    rec.write_bytes(b"precious")
    argv = ["demo", "--duration", "20", "--out", str(tmp_path / "d"), "--no-plots", "--mcap", str(rec)]
    assert main(argv) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert rec.read_bytes() == b"precious" and not (tmp_path / "d").exists()
    assert main([*argv, "--force"]) == 0
    assert mcap_io.recording_status(rec)["ended"] == "complete"


@pytest.mark.parametrize("problem", ["remote host", "busy port"])
def test_a_refused_session_file_leaves_every_existing_file_byte_identical(tmp_path, capsys, problem):
    import socket

    out = tmp_path / "precious.mcap"
    out.write_bytes(b"an hour of a session")
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    fox = "{host: 0.0.0.0}" if problem == "remote host" else f"{{port: {busy.getsockname()[1]}}}"
    cfg = tmp_path / "s.yaml"
    cfg.write_text(f"session: {{output: {out}, status: false, foxglove: {fox}}}\nsources:\n  - {{kind: sim}}\n")
    try:
        assert main(["live", "--config", str(cfg), "--force"]) == 2
    finally:
        busy.close()
    err = capsys.readouterr().err
    assert ("binds to loopback" if problem == "remote host" else "cannot listen") in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert out.read_bytes() == b"an hour of a session"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious.mcap", "s.yaml"]  # no partial file either


def test_sigterm_stops_a_session_without_a_recording_through_its_normal_end(tmp_path):
    import signal
    import subprocess
    import sys
    import threading

    from hdtfusion.app.live import STARTED

    cfg = tmp_path / "s.yaml"
    cfg.write_text("session: {status: false}\nsources:\n  - {kind: sim, speed: 2, duration_s: 600}\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "hdtfusion", "live", "--config", str(cfg)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    watchdog = threading.Timer(120.0, proc.kill)  # a hung session fails the test instead of hanging it
    watchdog.start()
    try:
        err = []
        for line in proc.stderr:  # the session says when it runs with its handlers in place
            err.append(line)
            if STARTED in line:
                break
        proc.send_signal(signal.SIGTERM)
        out, rest = proc.communicate()
    finally:
        watchdog.cancel()
    assert proc.returncode == 0, "".join(err) + rest[-1000:]
    assert "alignment steps" in out  # the session's summary: the sources were stopped, not killed


def test_a_signal_while_the_session_starts_stops_it_cleanly(tmp_path):
    """SIGTERM before the event loop runs (here: while the session file is read) is kept, and stops
    the session once it has started: the recording is closed and says how it ended."""
    import subprocess
    import sys

    cfg = tmp_path / "s.yaml"
    rec = tmp_path / "r.mcap"
    cfg.write_text(f"session: {{status: false, output: {rec}}}\nsources:\n  - {{kind: sim, duration_s: 600}}\n")
    code = (
        "import os, signal, sys\n"
        "from hdtfusion.app import live\n"
        "read = live.LiveConfig.from_yaml\n"
        "def reading(path):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    return read(path)\n"
        "live.LiveConfig.from_yaml = staticmethod(reading)\n"
        f"s = live.run({str(cfg)!r}, announce=False)\n"
        "print(s.ended)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-1000:]
    assert out.stdout.strip() == "stopped by SIGTERM"
    assert rec.exists() and mcap_io.recording_status(rec)["ended"] == "stopped by SIGTERM"


def test_align_warns_about_a_corrupted_chunk_or_fails_with_strict(recording, tmp_path, capsys):
    from hdtfusion.adapters.mcap_io.records import read_summary

    src = tmp_path / "bad.mcap"
    raw = bytearray(recording.read_bytes())
    with open(recording, "rb") as f:
        f.seek(0, 2)
        at, length, _ = read_summary(f, f.tell(), str(recording)).chunks[3]
    raw[at + length // 2] ^= 0x01
    src.write_bytes(bytes(raw))
    assert main(["align", str(src), "-o", str(tmp_path / "a.mcap"), "-q"]) == 0
    assert f"record at byte {at}: the chunk" in capsys.readouterr().err
    assert main(["align", str(src), "-o", str(tmp_path / "b.mcap"), "-q", "--strict"]) == 2
    assert "CRC does not match" in capsys.readouterr().err and not (tmp_path / "b.mcap").exists()


def test_wellbeing_writes_the_ergonomics_report_and_table(recording, tmp_path, capsys):
    out = tmp_path / "wb"
    assert main(["wellbeing", str(recording), "-o", str(out), "-q", "--no-plots", "--step", "2"]) == 0
    text = capsys.readouterr().out
    assert "frames of /xsens/skeleton" in text and "RULA action level 3 or 4" in text
    report = (out / "report.md").read_text()
    for heading in ("Time in each RULA action level", "Time in each REBA risk level", "ISO 11226 posture zones"):
        assert heading in report
    lines = (out / "indicators.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:5] == ["stamp", "rula_grand", "rula_action_level", "reba_final", "reba_risk_level"]
    assert 28 <= len(lines) - 1 <= 31  # 60 s in steps of 2 s
    stamps = [float(line.split(",")[0]) for line in lines[1:]]
    assert all(b - a == pytest.approx(2.0, abs=0.05) for a, b in itertools.pairwise(stamps))
    grand = [int(line.split(",")[1]) for line in lines[1:]]
    assert all(1 <= g <= 7 for g in grand)
    # the recording's Polar H10 RR and PLUX EDA: HRV and EDA sections and their window tables
    assert "HRV: mean HR" in text and "EDA:" in text
    assert "## Heart-rate variability" in report and "## Electrodermal activity" in report
    hrv = np.genfromtxt(out / "hrv.csv", delimiter=",", names=True)
    assert {"heart_rate_bpm", "rmssd_ms", "sdnn_ms"} <= set(hrv.dtype.names)
    assert np.all(np.diff(hrv["stamp"]) == pytest.approx(5.0)) and 60 < np.nanmedian(hrv["heart_rate_bpm"]) < 100
    rows = (out / "hrv.csv").read_text().splitlines()
    n_beats = rows[0].split(",").index("n_beats")
    assert all(r.split(",")[n_beats].isdigit() for r in rows[1:])  # counts as integers, not "7.000000"
    eda = np.genfromtxt(out / "eda.csv", delimiter=",", names=True)
    assert {"tonic_uS", "scr_rate_per_min"} <= set(eda.dtype.names)
    assert main(["wellbeing", str(recording), "-o", str(out), "-q", "--no-plots"]) == 2  # never over a report
    assert "pass --force" in capsys.readouterr().err


def test_every_time_table_of_wellbeing_adds_up_to_the_recording(recording, tmp_path):
    """Each level table's seconds, the "not scored" row included, add up to the skeleton stream's
    duration (within one frame), and REBA's "negligible" level (final score 1) is counted as a
    level: before, it always read 0.0 s and inflated every other share."""
    import re

    out = tmp_path / "wb"
    assert main(["wellbeing", str(recording), "-o", str(out), "-q", "--no-plots"]) == 0
    report = (out / "report.md").read_text()
    m = re.search(r"over ([0-9.]+) s\)", report)
    duration, frame = float(m.group(1)), 1.0 / 60.0
    for heading in ("### Time in each RULA action level", "### Time in each REBA risk level"):
        table = report.split(heading)[1].split("###")[0]
        rows = [r.split("|")[1:-1] for r in table.strip().splitlines()[2:]]
        seconds = [float(r[1]) for r in rows]
        assert sum(seconds) == pytest.approx(duration, abs=frame + 0.05 * len(rows)), heading  # 1 decimal each
        shares = [float(r[2].strip(" %")) for r in rows if r[2].strip()]
        assert sum(shares) == pytest.approx(100.0, abs=0.1 * len(shares)), heading


def test_rebas_negligible_level_counts_in_the_time_and_the_high_share():
    """REBA's risk level 0 ("negligible", final score 1) is a level, not "not computable"."""
    from hdtfusion import ergonomics as E
    from hdtfusion.app.wellbeing import high_share

    upright = {f: np.zeros(4) for f in E.JointAngles.__dataclass_fields__}
    upright["elbow_flexion_left"] = upright["elbow_flexion_right"] = np.full(4, 80.0)  # lower arm score 1
    bent = dict(upright, trunk_flexion=np.array([0.0, 0.0, 70.0, np.nan]))
    r = E.reba(E.JointAngles(**bent))
    assert r.final[:2].tolist() == [1, 1] and r.risk_level[:2].tolist() == [0, 0] and r.final[3] == 0
    assert r.risk_level[3] == E.NOT_SCORED and r.scored.tolist() == [True, True, True, False]
    stamps = np.arange(4.0)
    # the plain call is right: it dropped "negligible" (and said {} of a neutral posture) before
    levels = E.time_in_levels(r.risk_level, stamps)
    assert levels == r.time_in_levels(stamps) == E.time_in_levels(r.risk_level, stamps, scored=r.final > 0)
    assert levels[0] == (2.0, pytest.approx(2 / 3)) and E.unscored_seconds(r.risk_level, stamps) == 1.0
    neutral = E.reba(E.JointAngles(**upright))
    assert neutral.time_in_levels(stamps) == {0: (4.0, 1.0)}
    rula = E.rula(E.JointAngles(**bent))
    assert rula.action_level[3] == E.NOT_SCORED and sum(s for _, s in rula.time_in_levels(stamps).values()) == 1.0
    zones = E.posture_zones(E.JointAngles(**bent))["trunk"]
    assert zones[3] == E.NOT_SCORED and sum(s for _, s in E.time_in_levels(zones, stamps).values()) == 1.0
    assert high_share(r.risk_level, stamps) == pytest.approx(levels.get(3, (0, 0))[1] + levels.get(4, (0, 0))[1])
    assert sum(share for _, share in levels.values()) == pytest.approx(1.0)


def test_a_lost_frame_inside_a_held_bend_adds_no_rapid_change():
    """REBA's activity point for a rapid large change follows the stamps and leaves a missing trunk
    angle out: one lost frame inside a steady 50-degree bend added the point to 60 of 600 frames."""
    from hdtfusion import ergonomics as E

    T = 600
    stamps = np.arange(T) / 60.0
    angles = {f: np.full(T, 10.0) for f in E.JointAngles.__dataclass_fields__}
    angles["trunk_flexion"] = np.full(T, 50.0)
    steady = E.JointAngles(**angles)
    lost = dict(angles, trunk_flexion=angles["trunk_flexion"].copy())
    lost["trunk_flexion"][300] = np.nan
    dropped = E.JointAngles(**lost)
    base = E.reba(steady, stamps=stamps).final
    got = E.reba(dropped, stamps=stamps).final
    np.testing.assert_array_equal(np.delete(got, 300), np.delete(base, 300))
    # a gap in the stamps is not a rapid change either: 2 s apart, the trunk 60 degrees further
    gap = np.r_[stamps[:300], stamps[300:] + 2.0]
    far = dict(angles, trunk_flexion=np.r_[np.full(300, 0.0), np.full(300, 60.0)])
    moved = E.reba(E.JointAngles(**far), stamps=gap)
    near = E.reba(E.JointAngles(**far), stamps=stamps)
    activity = lambda r: r.final - r.score_c  # noqa: E731
    assert activity(moved)[300:].max() < activity(near)[300:].max()


def test_wellbeing_of_a_recording_with_physiology_only(tmp_path, capsys):
    sim = simulate(ScenarioConfig(duration_s=90.0, seed=2, outage_s=0))
    path = tmp_path / "physio.mcap"
    with mcap_io.Recorder(path) as rec:
        for _, stream, fields in sim.physiology.chunks(sim.config.start_time):
            if stream != "rr":  # HRV from R peaks of the ECG
                rec.write_signal(PHYSIOLOGY_TOPICS[stream], **fields)
    out = tmp_path / "wb"
    assert main(["wellbeing", str(path), "-o", str(out), "-q"]) == 0
    captured = capsys.readouterr()
    assert "no ergonomics" in captured.err and "HRV: mean HR" in captured.out
    assert "--reference-topic" not in captured.err  # wellbeing has no such option (it advised it)
    report = (out / "report.md").read_text()
    assert "R peaks found in the ECG" in report and "## Ergonomics" not in report
    assert (out / "physiology.png").stat().st_size > 0 and not (out / "indicators.csv").exists()
    # the one ECG pipeline (physio.ecg_process): its quality and polarity, and the nonlinear HRV
    assert "| ECG beats of good quality (template correlation ≥ 0.66) |" in report
    assert "| QRS polarity used | positive |" in report and "| DFA α1 (4-16 beats) |" in report


def test_wellbeing_of_an_ecg_with_an_electrode_off(tmp_path, capsys):
    """Twenty seconds of flat ECG (an electrode off) in a recording whose HRV comes from its R peaks:
    the report was refused as a whole ("Expected `rr_s` in seconds, each in (0, 5) s"); now the
    stretch is a gap and the HRV is that of the ECG on either side."""
    sim = simulate(ScenarioConfig(duration_s=120.0, seed=2, outage_s=0))
    path = tmp_path / "off.mcap"
    t0 = sim.config.start_time
    with mcap_io.Recorder(path) as rec:
        for _, stream, fields in sim.physiology.chunks(t0):
            if stream == "rr":
                continue
            if stream == "ecg":
                stamps = np.asarray(fields["stamps"], dtype=float)
                off = (stamps > t0 + 40.0) & (stamps < t0 + 60.0)
                fields = dict(fields, values=np.where(off, 0.0, np.asarray(fields["values"], dtype=float)))
            rec.write_signal(PHYSIOLOGY_TOPICS[stream], **fields)
    out = tmp_path / "wb"
    assert main(["wellbeing", str(path), "-o", str(out), "-q", "--no-plots"]) == 0
    assert "HRV: mean HR" in capsys.readouterr().out
    assert "R peaks found in the ECG" in (out / "report.md").read_text()


def test_wellbeing_leaves_out_an_rr_chunk_stamped_ten_years_ahead(tmp_path, capsys):
    """One RR notification stamped ten years ahead (a clock that jumped) made the windows loop
    through every 5 s of the ten years; now the chunk is left out, counted and said, and the rest of
    the recording is reported."""
    sim = simulate(ScenarioConfig(duration_s=120.0, seed=2, outage_s=0))
    path = tmp_path / "jump.mcap"
    k = 0
    with mcap_io.Recorder(path) as rec:
        for _, stream, fields in sim.physiology.chunks(sim.config.start_time):
            if stream == "rr":
                k += 1
                if k == 40:
                    fields = dict(fields, stamps=np.asarray(fields["stamps"]) + 10 * 365.25 * 86400)
            rec.write_signal(PHYSIOLOGY_TOPICS[stream], **fields)
    out = tmp_path / "wb"
    assert main(["wellbeing", str(path), "-o", str(out), "-q", "--no-plots"]) == 0
    report = (out / "report.md").read_text()
    assert "1 chunk of `/polar_h10/rr` were left out" in report
    hrv = np.genfromtxt(out / "hrv.csv", delimiter=",", names=True)
    assert len(hrv) <= 120 / 5 + 1 and np.nanmax(hrv["stamp"]) < sim.config.start_time + 200


def test_wellbeing_reports_a_recording_with_bad_samples(tmp_path, capsys):
    """One NaN in the ECG refused the whole report ("Expected `ecg` to be finite"), ergonomics
    included, and a SignalChunk whose values do not make whole samples crashed it: now the bad samples
    are left out or filled in, counted and said, and the malformed message skipped with a warning."""
    from hdtfusion.adapters.mcap_io import messages as M

    sim = simulate(ScenarioConfig(duration_s=90.0, seed=2, outage_s=0))
    path = tmp_path / "bad.mcap"
    n_rr = 0
    with mcap_io.Recorder(path) as rec:
        for _, s in ((e[0], e[2]) for e in sim.events()):
            rec.write_skeleton("/xsens/skeleton" if s.frame_id == "xsens" else "/markerless/skeleton", s)
        for _, stream, fields in sim.physiology.chunks(sim.config.start_time):
            values = np.array(fields["values"], dtype=float)
            if stream == "ecg" and not np.isnan(values).any():
                values[len(values) // 2] = np.nan
            if stream == "rr":
                n_rr += 1
                if n_rr in (10, 20, 30):
                    values[0] = (np.nan, 0.0, 812.0)[n_rr // 10 - 1]  # not finite, zero, milliseconds
            if stream == "ch1_eda" and n_rr == 40:
                values[:3] = np.nan
            rec.write_signal(PHYSIOLOGY_TOPICS[stream], **dict(fields, values=values))
        value = {  # three values for two channels
            "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "sensor": "plux", "unit": "uS", "sample_rate": 100.0, "channels": 2,
            "stamps": np.array([sim.config.start_time + 50.0]), "values": np.array([1.0, 2.0, 3.0]),
            "sensor_stamps_ns": np.zeros(0, dtype=np.int64), "gaps": 0,
        }  # fmt: skip
        rec.write_message(PHYSIOLOGY_TOPICS["ch1_eda"], M.ROS_NAMES["SignalChunk"], value, sim.config.start_time + 50)
    out = tmp_path / "wb"
    assert main(["wellbeing", str(path), "-o", str(out), "-q", "--no-plots"]) == 0
    assert "do not make whole samples" in capsys.readouterr().err
    report = (out / "report.md").read_text()
    assert "## Ergonomics" in report and "## Heart-rate variability" in report and "## Electrodermal" in report
    assert "3 samples of `/polar_h10/rr` were not seconds and were left out" in report
    assert "samples of `/plux/ch1_eda` were not finite and were filled in" in report


def test_wellbeing_writes_its_folder_whole(recording, tmp_path, capsys, monkeypatch):
    """A folder that holds anything is refused without --force (before, only report.md was checked and
    an indicators.csv beside no report was replaced), and with it too when hdtfusion did not write it;
    an interrupted --force leaves the old folder as it was, with the new part in DIR.partial/; a
    complete run removes the partial folders earlier runs left."""
    from hdtfusion.app import wellbeing
    from hdtfusion.outputs import MARK

    out = tmp_path / "wb"
    out.mkdir()
    (out / "indicators.csv").write_text("mine\n")
    argv = ["wellbeing", str(recording), "-o", str(out), "-q", "--no-plots"]
    assert main(argv) == 2
    assert "exists and is not empty; pass --force" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 2  # a folder of the user's own: never removed
    assert f"was not written by hdtfusion (it has no {MARK})" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["indicators.csv"]
    (out / "indicators.csv").unlink()
    assert main(argv) == 0  # an empty folder is used
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert MARK in before
    real = wellbeing.write_wellbeing

    def interrupted(*args, **kwargs):
        real(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(wellbeing, "write_wellbeing", interrupted)
    assert main([*argv, "--force"]) == 130
    assert "what was done is in" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the old folder, as it was
    assert (tmp_path / "wb.partial" / "report.md").exists()
    monkeypatch.setattr(wellbeing, "write_wellbeing", real)
    assert main([*argv, "--force"]) == 0
    assert (out / "report.md").exists() and (out / MARK).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wb"]  # the stale wb.partial/ is gone


def test_a_complete_output_removes_the_partial_files_earlier_runs_left(recording, tmp_path):
    out = tmp_path / "a.mcap"
    for stale in ("a.partial.mcap", "a.partial-3.mcap"):
        (tmp_path / stale).write_bytes(b"cut short")
    (tmp_path / "a.partial.notes").write_text("not ours")
    assert main(["align", str(recording), "-o", str(out), "-q"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "a.partial.notes"]


def test_wellbeing_refuses_a_stream_that_is_not_inertial(recording, tmp_path, capsys):
    argv = ["wellbeing", str(recording), "-o", str(tmp_path / "wb"), "-q", "--moving-topic", "/markerless/skeleton"]
    assert main(argv) == 2
    assert "not an Xsens MVN skeleton stream" in capsys.readouterr().err


def test_progress_says_done_only_for_work_that_was_done():
    """`align` after Ctrl-C printed "[####] done in 7.1 s" and then "interrupted"."""
    import io

    from hdtfusion.progress import Progress

    for exc, says in ((None, "done in"), (KeyboardInterrupt, "interrupted after"), (ValueError, "stopped by an error")):
        out = io.StringIO()
        try:
            with Progress(10, "aligning", stream=out) as bar:
                bar.update(3)
                if exc is not None:
                    raise exc
        except (KeyboardInterrupt, ValueError):
            pass
        assert says in out.getvalue() and ("done" in out.getvalue()) == (exc is None)


def test_info_shows_the_file_and_its_rates_and_says_it_as_json(recording, capsys):
    """What `mcap info` and `ros2 bag info` show: size, chunks, compression, per-topic rate, the
    recording's metadata; and all of it as JSON."""
    assert main(["info", str(recording)]) == 0
    text = capsys.readouterr().out
    assert "chunks (" in text and "zstd" in text and " Hz" in text and "recorded by hdtfusion" in text
    assert main(["info", str(recording), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["size_bytes"] == recording.stat().st_size and info["chunks"] > 0 and info["summary"]
    assert set(info["compression"]) == {"zstd"} and info["recording"]["ended"] == "complete"
    rates = {t["topic"]: t["rate_hz"] for t in info["topics"]}
    assert rates["/xsens/skeleton"] == pytest.approx(60.0, rel=0.02)


def _demo_cell(tmp_path):
    import yaml

    from hdtfusion.app.sim import demo_workcell

    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump({"workcell": demo_workcell().to_dict()}))
    return path


def test_wellbeing_with_a_workcell_aligns_first_and_writes_the_zones(recording, tmp_path, capsys):
    out = tmp_path / "wb"
    assert main(["wellbeing", str(recording), "-o", str(out), "-q", "--workcell", str(_demo_cell(tmp_path))]) == 0
    cap = capsys.readouterr()
    assert "holds no /hdtfusion/aligned_skeleton: aligning it first into aligned.mcap" in cap.err
    assert "floor extent of the pelvis track: a " in cap.err  # what a user measures the polygons against
    assert "visits to 6 zones" in cap.out
    assert (out / "aligned.mcap").exists() and (out / "floor_plan.png").stat().st_size > 0
    zones = (out / "zones.csv").read_text().splitlines()
    assert zones[0].split(",")[:5] == ["zone", "kind", "time_s", "visits", "intrusions"]
    rows = {r.split(",")[0]: r.split(",") for r in zones[1:]}
    assert set(rows) == {"station 1", "station 2", "station 3", "cobot", "station 4", "aisle", "outside"}
    total = sum(float(r[2]) for r in rows.values())
    aligned = list(mcap_io.read_skeletons(out / "aligned.mcap", "/hdtfusion/aligned_skeleton"))
    span = aligned[-1].stamp - aligned[0].stamp
    assert total == pytest.approx(span, abs=0.1)  # the zones' times add up to the aligned series
    assert float(rows["station 1"][2]) > 50  # the first minute is spent at station 1
    visits = (out / "visits.csv").read_text().splitlines()
    assert visits[0] == "zone,start_s,end_s,duration_s,walked_m" and visits[1].startswith("station 1,")
    assert (out / "intrusions.csv").read_text().startswith("zone,start_s,end_s,min_distance_m")
    report = (out / "report.md").read_text()
    assert "## Workcell" in report and "| station 1 | station |" in report and "floor extent" in report


def test_wellbeing_uses_the_alignment_a_recording_holds(aligned, tmp_path, capsys):
    out = tmp_path / "wb"
    assert (
        main(["wellbeing", str(aligned), "-o", str(out), "-q", "--no-plots", "--workcell", str(_demo_cell(tmp_path))])
        == 0
    )
    assert "aligning it first" not in capsys.readouterr().err
    assert not (out / "aligned.mcap").exists() and (out / "zones.csv").exists()


def test_wellbeing_refuses_a_bad_workcell_before_the_work(recording, tmp_path, capsys):
    cell = tmp_path / "cell.yaml"
    cell.write_text("workcell:\n  zones:\n    - {name: a, kind: station, polygon: [[0, 0], [1, 0]]}\n")
    out = tmp_path / "wb"
    assert main(["wellbeing", str(recording), "-o", str(out), "--workcell", str(cell)]) == 2
    err = capsys.readouterr().err
    assert "workcell.zones[0].polygon" in err and "at least 3 points" in err
    assert not out.exists()


def test_every_figure_of_wellbeing_says_what_it_shows(recording, tmp_path, monkeypatch):
    """Each figure has a title (the figure's or its top panel's) and a legend wherever a panel holds
    more than one labelled series (they had neither before)."""
    pytest.importorskip("matplotlib", reason="the [plots] extra is not installed")
    from .helpers import capture_figures, figure_troubles

    saved = capture_figures(monkeypatch)
    cell = _demo_cell(tmp_path)
    assert main(["wellbeing", str(recording), "-o", str(tmp_path / "wb"), "-q", "--workcell", str(cell)]) == 0
    assert {"ergonomics_timeline.png", "ergonomics_angles.png", "physiology.png", "floor_plan.png"} <= set(saved)
    assert [t for name, fig in saved.items() for t in figure_troubles(name, fig)] == []


def test_wellbeing_interrupted_before_any_file_leaves_no_empty_folder(recording, tmp_path, capsys, monkeypatch):
    """It said "what was done is in int_wb.partial" of an empty folder, and left it behind."""
    from hdtfusion.app import wellbeing

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(wellbeing, "score_recording", interrupted)
    out = tmp_path / "int_wb"
    assert main(["wellbeing", str(recording), "-o", str(out), "-q"]) == 130
    assert f"{out} was not written; nothing was done yet" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("hidden", "argv", "extra"),
    [
        ("matplotlib", ["demo", "--duration", "30", "--out", "{tmp}/d"], "plots"),
        ("zstandard", ["demo", "--duration", "30", "--no-plots", "--out", "{tmp}/d", "--mcap", "{tmp}/s.mcap"], "mcap"),
        ("matplotlib", ["wellbeing", "{rec}", "-o", "{tmp}/w", "-q"], "plots"),
        ("zstandard", ["align", "{rec}", "-o", "{tmp}/a.mcap", "-q"], "mcap"),
    ],
)
def test_a_missing_extra_is_named_before_any_work(recording, tmp_path, hidden, argv, extra):
    """In a core-only install, demo simulated and aligned before it failed on matplotlib, and
    ``demo --no-plots --mcap`` wrote its report folder before it failed on zstandard (exit 2, and a
    folder that blocked the rerun). Now the extra is named first and nothing is written."""
    import subprocess
    import sys

    args = [a.format(tmp=tmp_path, rec=recording) for a in argv]
    code = (
        f"import sys; sys.modules[{hidden!r}] = None\n"  # the module cannot be imported, as when not installed
        "from hdtfusion.app.cli import main\n"
        f"sys.exit(main({args!r}))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert f'pip install "hdtfusion[{extra}]"' in proc.stderr and "Traceback" not in proc.stderr
    assert "aligner:" not in proc.stdout + proc.stderr  # said once the work starts: it never did
    assert list(tmp_path.iterdir()) == []


def test_wellbeing_gives_the_relative_heart_rate_and_the_cardiovascular_load(recording, tmp_path, capsys):
    """%HRR per window in hrv.csv, and its mean over the recording in the report, against the 30 %
    limit of an eight-hour day; not computed (and said why) without a maximal heart rate."""
    import csv

    from hdtfusion import physio

    out = tmp_path / "wb"
    argv = ["wellbeing", str(recording), "-o", str(out), "-q", "--no-plots", "--hr-rest", "62", "--age", "40"]
    assert main(argv) == 0
    rows = list(csv.DictReader(open(out / "hrv.csv")))
    hr = np.array([float(r["heart_rate_bpm"]) for r in rows])
    hrr = np.array([float(r["hrr_pct"]) for r in rows])
    np.testing.assert_allclose(hrr, 100 * (hr - 62) / (180 - 62), rtol=1e-6, atol=1e-5, equal_nan=True)
    report = (out / "report.md").read_text()
    load = physio.cardiovascular_load(hrr)
    assert f"is **{load:.1f} %**" in report and "HR_rest 62 bpm (given)" in report
    assert "HR_max 180 bpm (208 - 0.7 x age 40 (Tanaka))" in report and "limit of 30 %" in report
    plain = tmp_path / "plain"
    assert main(["wellbeing", str(recording), "-o", str(plain), "-q", "--no-plots"]) == 0
    assert "Relative heart rate (%HRR): not computed" in (plain / "report.md").read_text()
    assert "hrr_pct" not in (plain / "hrv.csv").read_text().splitlines()[0]
    capsys.readouterr()
    assert main([*argv[:-4], "--hr-rest", "90", "--hr-max", "80"]) == 2  # refused before the work
    assert "Expected `hr_max` above `hr_rest`" in capsys.readouterr().err


def test_info_of_a_cut_file_does_not_count_chunks_it_cannot_index(recording, tmp_path, capsys):
    """A cut file printed "0 chunks (none), 0.0 MB of messages" beside its 8,215 messages, with two
    overlapping warnings."""
    cut = tmp_path / "cut.mcap"
    data = recording.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert main(["info", str(cut)]) == 0
    out = capsys.readouterr().out
    assert "0 chunks" not in out and "its chunks not indexed" in out
    assert out.count("no summary") == 1 and "messages over" in out


def test_info_lists_any_valid_mcap_and_the_commands_say_what_they_need(tmp_path, capsys):
    """A JSON-encoded MCAP written with the mcap library gave "cannot resolve the message type 'Pose'"
    (exit 2) where ``mcap info`` lists any valid file."""
    import json

    from mcap.writer import Writer

    path = tmp_path / "json.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel("/pose", "json", w.register_schema("Pose", "jsonschema", b"{}"))
        for k in range(10):
            w.add_message(cid, k * 10**8, json.dumps({"x": k}).encode(), k * 10**8)
        w.finish()
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "/pose  Pose (json)" in out and "10 messages" in out
    assert main(["align", str(path), "-o", str(tmp_path / "a.mcap"), "-q"]) == 2
    err = capsys.readouterr().err
    assert (
        "holds no skeleton topic hdtfusion reads: it reads ROS 2 CDR skeletons" in err and "/pose (Pose (json))" in err
    )


def test_a_rosbag2_folder_is_taken_as_its_recording(recording, tmp_path, capsys):
    """A rosbag2 folder (metadata.yaml beside the .mcap) was refused as "a folder, not an MCAP
    recording", where ros2 bag info and ros2 bag play take the folder."""
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 5, storage_identifier: mcap}\n")
    (bag / "bag_0.mcap").write_bytes(recording.read_bytes())
    assert main(["info", str(bag)]) == 0
    assert "/xsens/skeleton" in capsys.readouterr().out
    assert main(["align", str(bag), "-o", str(tmp_path / "a.mcap"), "-q"]) == 0
    (bag / "bag_1.mcap").write_bytes(b"")
    assert main(["info", str(bag)]) == 2
    assert "split into 2 files: give one of them (bag_0.mcap, bag_1.mcap)" in capsys.readouterr().err


def test_the_zones_table_gives_each_zones_relative_heart_rate(recording, tmp_path):
    """#41: %HRR per zone in zones.csv, the time-weighted mean of the windows' (linear in the heart
    rate, so it is the formula applied to the zone's heart rate)."""
    import csv

    out = tmp_path / "wb"
    argv = ["wellbeing", str(recording), "-o", str(out), "-q", "--no-plots", "--workcell", str(_demo_cell(tmp_path))]
    assert main([*argv, "--hr-rest", "62", "--age", "40"]) == 0
    rows = list(csv.DictReader(open(out / "zones.csv")))
    hr = np.array([float(r["heart_rate_bpm"]) for r in rows])
    hrr = np.array([float(r["hrr_pct"]) for r in rows])
    assert np.isfinite(hrr).any()
    np.testing.assert_allclose(hrr, 100 * (hr - 62) / (180 - 62), atol=1e-5, equal_nan=True)  # 6 decimals
