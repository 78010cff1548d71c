"""hdtfusion batch: a folder of recordings on a local Dask cluster (127.0.0.1)."""

import math

import pytest

from hdtfusion.app.align_job import align_recording
from hdtfusion.app.cli import main
from hdtfusion.app.sim import ScenarioConfig, simulate
from hdtfusion.app.sim.record import write_session

distributed = pytest.importorskip("distributed", reason="the [batch] extra is not installed")
pq = pytest.importorskip("pyarrow.parquet", reason="the [batch] extra is not installed")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("study")
    for k in range(2):
        sim = simulate(ScenarioConfig(duration_s=45.0, seed=10 + k, outage_s=0))
        write_session(d / f"s{k}.mcap", sim, progress=False, markers=False)
    (d / "broken.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)  # the magic, then nothing
    (d / "notes.txt").write_text("not a recording")
    return d


@pytest.mark.slow  # a Dask cluster's start-up
def test_batch_aligns_scores_and_summarises_every_recording(folder, tmp_path, capsys):
    from hdtfusion.app.batch_runner import COLUMNS

    out = tmp_path / "out"
    cell = _cell_file(tmp_path)
    argv = ["batch", str(folder), "-o", str(out), "--workers", "2", "-q", "--workcell", str(cell)]
    assert main(argv) == 1  # one failed: not a success
    said = capsys.readouterr().out
    assert "2 of 3 recordings done" in said and "broken.mcap: FAILED" in said and "zones.parquet" in said
    zones = pq.read_table(out / "zones.parquet").to_pylist()
    assert sorted({z["path"].rsplit("/", 1)[-1] for z in zones}) == ["s0.mcap", "s1.mcap"]
    assert len(zones) == 2 * 7  # six zones and the time outside them, per recording
    table = pq.read_table(out / "summary.parquet")
    assert tuple(table.column_names) == COLUMNS
    rows = {r["path"].rsplit("/", 1)[-1]: r for r in table.to_pylist()}
    assert set(rows) == {"broken.mcap", "s0.mcap", "s1.mcap"}
    assert not rows["broken.mcap"]["ok"] and rows["broken.mcap"]["error"]
    for name in ("s0.mcap", "s1.mcap"):
        r = rows[name]
        assert r["ok"] and r["error"] == ""
        # the same numbers `hdtfusion align` gives for the same recording
        direct = align_recording(folder / name, tmp_path / f"direct-{name}", progress=False)
        assert r["steps"] == direct.steps and r["skipped"] == sum(direct.skipped.values())
        by_reason = {k: v for k, v in r.items() if k.startswith("skipped_")}
        assert sum(by_reason.values()) == r["skipped"] and all(isinstance(v, int) for v in by_reason.values())
        assert by_reason["skipped_mirrored_reference_skeleton"] == r["flips"]
        assert r["drift_translation_mm_s"] == direct.drift_translation_mm_s
        assert r["drift_rotation_mrad_s"] == direct.drift_rotation_mrad_s
        assert r["residual_median_m"] == direct.residual_median_m < 0.15
        assert 40 < r["duration_s"] < 50
        assert 60 < r["heart_rate_bpm"] < 100 and math.isfinite(r["rmssd_ms"]) and 0 <= r["rula_high_share"] <= 1
        stem = name.removesuffix(".mcap")
        assert (out / stem / "aligned.mcap").is_file() and (out / stem / "wellbeing" / "report.md").is_file()
    assert main(["batch", str(folder), "-o", str(out), "-q"]) == 2  # never over a summary
    assert "pass --force" in capsys.readouterr().err


def _cell_file(tmp_path):
    import yaml

    from hdtfusion.app.sim import demo_workcell

    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump({"workcell": demo_workcell().to_dict()}))
    return path


def test_a_recording_with_a_workcell_gives_one_row_per_zone(folder, tmp_path):
    from hdtfusion.app.batch_runner import process_recording, write_zones
    from hdtfusion.app.sim import demo_workcell
    from hdtfusion.workcell import ZONE_COLUMNS

    row = process_recording(str(folder / "s0.mcap"), str(tmp_path / "s0"), workcell=demo_workcell().to_dict())
    assert row["ok"], row["error"]
    zones = {z["zone"]: z for z in row["zones"]}
    assert list(zones) == ["station 1", "station 2", "station 3", "cobot", "station 4", "aisle", "outside"]
    assert zones["station 1"]["time_s"] > 40 and zones["station 1"]["visits"] == 1  # 45 s at the first station
    assert sum(z["time_s"] for z in zones.values()) == pytest.approx(row["duration_s"], abs=1.0)
    assert (tmp_path / "s0" / "wellbeing" / "zones.csv").is_file()
    write_zones([row, {"ok": False}], tmp_path / "zones.parquet")
    table = pq.read_table(tmp_path / "zones.parquet")
    assert tuple(table.column_names) == ("path", "operator", *ZONE_COLUMNS) and table.num_rows == 7


@pytest.mark.slow  # a Dask cluster's start-up
def test_batch_on_an_existing_scheduler(folder, tmp_path):
    from hdtfusion.app.batch_runner import run_batch

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as c:
        rows = run_batch(folder, tmp_path / "o", scheduler=c.scheduler_address, wellbeing=False, progress=False)
    assert [r["ok"] for r in rows] == [False, True, True]  # broken.mcap, s0, s1: in name order
    assert math.isnan(rows[1]["heart_rate_bpm"])  # scoring was turned off
    assert not (tmp_path / "o" / "s0" / "wellbeing").exists()


def test_batch_refuses_an_empty_folder(tmp_path, capsys):
    assert main(["batch", str(tmp_path), "-o", str(tmp_path / "o"), "-q"]) == 2
    assert "holds no .mcap recording" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["batch", str(tmp_path), "-o", str(tmp_path / "o"), "--workers", "0"])
    assert info.value.code == 2 and "whole number >= 1" in capsys.readouterr().err


def test_batch_says_what_its_input_is_when_it_is_not_a_folder_of_recordings(tmp_path, capsys):
    """A missing folder and a file both got "holds no .mcap recording"."""
    (tmp_path / "one.mcap").write_bytes(b"")
    for given, says in ((tmp_path / "nothing", "does not exist"), (tmp_path / "one.mcap", "is a file")):
        assert main(["batch", str(given), "-o", str(tmp_path / "out"), "-q"]) == 2
        assert says in capsys.readouterr().err


@pytest.mark.slow  # a Dask cluster's start-up
def test_the_local_clusters_workers_keep_glibcs_own_malloc_thresholds(monkeypatch):
    """Dask's MALLOC_TRIM_THRESHOLD_ made every large allocation of an alignment a fresh mapping."""
    import os

    from hdtfusion.app.batch_runner import local_cluster

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    cluster, client = local_cluster(1)
    try:
        assert list(client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_")).values()) == [None]
        assert list(client.run(lambda: os.environ.get("OMP_NUM_THREADS")).values()) == ["1"]  # Dask's others stay
    finally:
        client.close()
        cluster.close()


@pytest.mark.slow  # a Dask cluster's start-up
def test_the_local_cluster_refuses_a_client_without_its_credentials():
    """With `hdtfusion batch` running, a client started as another local user ran a function on the
    workers and the scheduler as the batch's user: the cluster now speaks TLS with credentials made
    for this process alone, and has no dashboard."""
    from hdtfusion.app.batch_runner import local_cluster

    cluster, client = local_cluster(1)
    try:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        assert client.submit(sum, [1, 2]).result(timeout=60) == 3  # its own client works
        with pytest.raises((OSError, TimeoutError)):
            distributed.Client(address.replace("tls://", "tcp://"), timeout=3)  # no credentials, no TLS
        from distributed.security import Security

        with pytest.raises((OSError, TimeoutError)):  # TLS with credentials of its own: not trusted
            distributed.Client(address, security=Security.temporary(), timeout=3)
        import urllib.error
        import urllib.request

        port = cluster.scheduler.http_server.port
        assert port != 8787
        for route in ("/json/identity.json", "/status", "/health"):
            with pytest.raises(urllib.error.HTTPError, match="404"):
                urllib.request.urlopen(f"http://127.0.0.1:{port}{route}", timeout=10)
    finally:
        client.close()
        cluster.close()


@pytest.mark.slow  # a Dask cluster's start-up
def test_ctrl_c_keeps_what_was_done_and_says_what_is_unfinished(folder, tmp_path, capfd, monkeypatch):
    """Ctrl-C after the first recording: exit 130, a summary of what was done (the others
    'interrupted') in the partial folder, the unfinished files named, and none of Dask's log lines
    about the tasks and workers it stopped."""
    real = distributed.wait
    finished = []

    def first_then_ctrl_c(futures, **kwargs):
        if finished:  # a recording is done: the user presses Ctrl-C
            raise KeyboardInterrupt
        result = real(futures[:1], **{**kwargs, "timeout": 120})  # the first recording alone, to its end
        finished.extend(result.done)
        return result

    monkeypatch.setattr(distributed, "wait", first_then_ctrl_c)
    out = tmp_path / "out"
    assert main(["batch", str(folder), "-o", str(out), "--workers", "2", "-q", "--no-wellbeing"]) == 130
    err = capfd.readouterr().err
    assert "interrupted:" in err and "out.partial" in err
    for noise in ("CancelledError", "still alive after", "killing", "Traceback"):
        assert noise not in err, noise
    rows = pq.read_table(tmp_path / "out.partial" / "summary.parquet").to_pylist()
    assert len(rows) == 3 and sum(r["error"] == "interrupted" for r in rows) == 2
    assert not out.exists()


@pytest.mark.slow  # a Dask cluster's start-up and a worker's restart
def test_a_recording_over_its_time_limit_is_stopped_and_the_others_go_on(folder, tmp_path):
    """One recording's job never ends (as one RR stamp ten years ahead once made it): past its
    limit it is cancelled, its worker restarted, and its row says so; the next recording runs on
    the restarted worker."""
    from hdtfusion.app.batch_runner import process_recording, run_batch

    def task(path, out_dir, config, wellbeing, workcell):
        import time

        while path.endswith("s0.mcap"):
            time.sleep(0.1)
        return process_recording(path, out_dir, config, False, workcell)

    rows = run_batch(folder, tmp_path / "o", workers=1, wellbeing=False, progress=False, timeout_s=4.0, task=task)
    by_name = {r["path"].rsplit("/", 1)[-1]: r for r in rows}
    assert by_name["s0.mcap"]["error"] == "timed out after 4 s (--timeout)" and not by_name["s0.mcap"]["ok"]
    assert by_name["s1.mcap"]["ok"] and by_name["s1.mcap"]["steps"] > 0
    assert "timed out" not in by_name["broken.mcap"]["error"]
    table = pq.read_table(tmp_path / "o" / "summary.parquet").to_pydict()
    assert table["error"][table["path"].index(by_name["s0.mcap"]["path"])].startswith("timed out")


def test_the_default_time_limit_follows_the_recordings_duration(folder):
    from hdtfusion.adapters import mcap_io

    from hdtfusion.app.batch_runner import default_timeout

    infos = [t for t in mcap_io.topics(folder / "s0.mcap") if t.count]
    span_s = max(t.end for t in infos) - min(t.start for t in infos)  # of the messages' stamps
    assert span_s == pytest.approx(45.0, abs=1.0)  # the simulated session's 45 s
    assert default_timeout(folder / "s0.mcap") == pytest.approx(60.0 + 0.5 * span_s)
    assert default_timeout(folder / "broken.mcap") == 60.0  # no message: its job fails at once, saying why
    assert default_timeout(folder / "notes.txt") == 600.0  # not a recording at all: ten minutes


def _security_file(tmp_path, security, **change):
    paths = {}
    for key in ("tls_ca_file", "tls_client_cert", "tls_client_key"):
        p = tmp_path / f"{key}.pem"
        p.write_text(getattr(security, key))
        paths[key] = str(p)
    paths.update(change)
    f = tmp_path / "security.yaml"
    f.write_text("".join(f"{k}: {v}\n" for k, v in paths.items() if v is not None))
    return f


@pytest.mark.slow  # a Dask cluster's start-up
def test_an_existing_tls_scheduler_is_used_with_a_security_file(folder, tmp_path):
    import hdtfusion as hf
    from hdtfusion.app.batch_runner import load_security, local_cluster, run_batch

    cluster, client = local_cluster(1)
    try:
        address = cluster.scheduler_address
        sec_file = _security_file(tmp_path, client.security)
        rows = run_batch(
            folder, tmp_path / "o", scheduler=address, security=load_security(sec_file), wellbeing=False, progress=False
        )
        assert [r["ok"] for r in rows] == [False, True, True]
        with pytest.raises(hf.ConfigError, match="needs --security FILE"):  # Dask's TypeError before
            run_batch(folder, tmp_path / "o2", scheduler=address, wellbeing=False, progress=False)
    finally:
        client.close()
        cluster.close()


def test_a_tls_scheduler_without_a_security_file_is_refused_in_one_line(folder, tmp_path, capsys):
    """It warned "connecting without TLS" and failed with Dask's "TLS expects a 'ssl_context'
    argument"."""
    from hdtfusion.app.cli import main

    out = tmp_path / "o"
    assert main(["batch", str(folder), "-o", str(out), "-q", "--scheduler", "tls://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "a tls:// scheduler (tls://127.0.0.1:9) needs --security FILE" in err and err.count("\n") == 1, err
    assert not out.exists() and not list(tmp_path.glob("o.partial*"))


def test_a_security_file_is_checked_before_connecting(tmp_path, capsys):
    import hdtfusion as hf
    from hdtfusion.app.batch_runner import load_security

    class Fake:
        tls_ca_file = tls_client_cert = tls_client_key = "-----BEGIN CERTIFICATE-----\nabc\n"

    for change, key in [
        ({"tls_ca_file": None}, "tls_ca_file"),
        ({"tls_client_cert": str(tmp_path / "missing.pem")}, "tls_client_cert"),
        ({"tls_password": "x"}, "tls_password"),
    ]:
        with pytest.raises(hf.ConfigError) as info:
            load_security(_security_file(tmp_path, Fake, **change))
        assert info.value.key == key and "security.yaml" in str(info.value), info.value
    f = _security_file(tmp_path, Fake)
    assert main(["batch", str(tmp_path), "-o", str(tmp_path / "o"), "--security", str(f), "-q"]) == 2
    assert "--security is for --scheduler" in capsys.readouterr().err


def test_a_recordings_warnings_are_in_its_row_not_raw_on_the_terminal(folder, tmp_path):
    """The workers printed ``reader.py:101: RuntimeWarning: ... is truncated`` raw on the terminal;
    each recording's warnings are now its row's ``warnings``, each once, and none escapes the job."""
    import warnings

    from hdtfusion.app.batch_runner import process_recording

    data = (folder / "s0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning that left the job would fail here
        row = process_recording(str(cut), str(tmp_path / "cut"), wellbeing=False)
        whole = process_recording(str(folder / "s0.mcap"), str(tmp_path / "s0"), wellbeing=False)
    assert row["ok"] and "is truncated or damaged" in row["warnings"]
    assert len(row["warnings"].split(" | ")) == len(set(row["warnings"].split(" | ")))  # each once
    assert whole["ok"] and whole["warnings"] == ""
