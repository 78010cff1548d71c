"""Crash consistency of the recorder: signals at random moments leave files whose summary, indexes
and CRCs agree with what is stored (checked by the mcap package's reader); a killed recording keeps
what the flush timer wrote, even when the writes had stopped; `hdtfusion recover` makes it whole."""

import io
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

pytest.importorskip("zstandard", reason="the [mcap] extra is not installed")
from hdtfusion.adapters import mcap_io
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import breakup_chunk

WRITER = textwrap.dedent("""
    import sys, numpy as np, hdtfusion as hf
    from hdtfusion.adapters import mcap_io
    rng = np.random.default_rng(int(sys.argv[2]))
    pos = rng.normal(size=(23, 3))
    with mcap_io.Recorder(sys.argv[1], chunk_size=int(sys.argv[3]), flush_interval=0.01) as rec:
        k = 0
        while True:  # as fast as it goes: chunks close and flush all the time
            rec.write_skeleton("/s", hf.Skeleton(np.arange(23), pos, 1000.0 + k * 0.001, "x", check=True))
            if k % 3 == 0:
                t = [1000.0 + k * 0.001]
                rec.write_signal("/e", sensor="eda", unit="uS", sample_rate=100.0, stamps=t, values=[k])
            if k == 0:
                print("ready", flush=True)  # once a message is written: the file has something to keep
            k += 1
""")


def check_consistent(path) -> int:
    """Every claim of the file's summary holds, as the mcap package reads it with CRCs checked:
    statistics = the messages stored, per channel; every chunk and message index points at its
    record. Returns the number of messages."""
    blob = path.read_bytes()
    reader = make_reader(io.BytesIO(blob), validate_crcs=True)
    summary = reader.get_summary()
    assert summary is not None, "no summary"
    got: dict[int, int] = {}
    for _, ch, _m in reader.iter_messages(log_time_order=False):
        got[ch.id] = got.get(ch.id, 0) + 1
    stats = summary.statistics
    assert stats.message_count == sum(got.values())
    assert {k: v for k, v in stats.channel_message_counts.items() if v} == got
    assert stats.chunk_count == len(summary.chunk_indexes)
    f = io.BytesIO(blob)
    for ci in summary.chunk_indexes:
        f.seek(ci.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(f))
        records = list(breakup_chunk(chunk, validate_crc=True))
        n_in_chunk = sum(type(r).__name__ == "Message" for r in records)
        import zstandard

        raw = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        entries = 0
        for cid, off in ci.message_index_offsets.items():
            f.seek(off + 9)
            index = MessageIndex.read(ReadDataStream(f))
            for log_time, rec_off in index.records:
                ch, _, lt = struct.unpack_from("<HIQ", raw, rec_off + 9)
                assert raw[rec_off] == 0x05 and (ch, lt) == (cid, log_time)
                entries += 1
        assert entries == n_in_chunk
    return sum(got.values())


def _run_once(tmp, k: int):
    rng = np.random.default_rng(k)
    path = tmp / f"r{k}.mcap"
    chunk = int(rng.choice([2048, 16384, 131072]))
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path), str(k), str(chunk)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(float(rng.uniform(0.02, 0.3)))
    proc.send_signal(signal.SIGINT if k % 2 else signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    return path, proc.returncode, err


@pytest.mark.slow
def test_signals_at_random_moments_leave_consistent_files(tmp_path):
    runs = 100
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        results = list(pool.map(lambda k: _run_once(tmp_path, k), range(runs)))
    consistent = 0
    for path, rc, err in results:
        assert rc != 0 and "KeyboardInterrupt" in err, err[-500:]
        n = check_consistent(path)
        assert mcap_io.recording_status(path)["ended"] == "interrupted"
        assert n > 0
        consistent += 1
    assert consistent == runs


IDLE = textwrap.dedent("""
    import sys, time, numpy as np, hdtfusion as hf
    from hdtfusion.adapters import mcap_io
    with mcap_io.Recorder(sys.argv[1], flush_interval=0.2) as rec:
        for k in range(350):
            rec.write_skeleton("/s", hf.Skeleton(np.arange(3), np.zeros((3, 3)), 1000.0 + k, "x"))
            time.sleep(0.002)
        print("idle", flush=True)
        time.sleep(60)
""")


def test_a_killed_idle_recording_has_everything_the_timer_flushed(tmp_path):
    path = tmp_path / "idle.mcap"
    proc = subprocess.Popen([sys.executable, "-c", IDLE, str(path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "idle"
    time.sleep(0.6)  # no write comes any more: only the timer can flush the last chunk
    proc.kill()
    proc.wait(10)
    with pytest.warns(RuntimeWarning, match="truncated"):
        n = len(list(mcap_io.read_skeletons(path, "/s")))
    assert n == 350
    assert mcap_io.recording_status(path) is None  # killed: no summary, no status


def test_recover_rewrites_a_killed_recording_that_every_mcap_tool_opens(tmp_path):
    from hdtfusion.app.cli import main

    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", IDLE, str(path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "idle"
    time.sleep(0.6)
    proc.kill()
    proc.wait(10)
    out = tmp_path / "whole.mcap"
    assert main(["recover", str(path), "-o", str(out)]) == 0
    assert check_consistent(out) == 350
    status = mcap_io.recording_status(out)
    assert status["ended"].startswith("recovered") and status["messages"] == "350"
    # it ended with its last message, not at the time of the recovery (0.6 s and more later)
    from hdtfusion.adapters.mcap_io.recovery import _iso

    times = [m.log_time for _, _, m in mcap_io.iter_raw(out)]
    assert (status["started_at"], status["ended_at"]) == (_iso(min(times)), _iso(max(times)))
    assert main(["recover", str(path), "-o", str(out)]) == 2  # never over an existing file


def test_recovering_a_whole_recording_keeps_how_it_ended_and_when_it_started(tmp_path):
    """`recover` on a complete file wrote one that `info` called partial, started at the recovery."""
    from hdtfusion.app.cli import main

    src = tmp_path / "whole.mcap"
    with mcap_io.Recorder(src) as rec:
        rec.write_signal("/s", sensor="x", unit="s", sample_rate=0.0, stamps=[1.0], values=[0.8])
    before = mcap_io.recording_status(src)
    out = tmp_path / "again.mcap"
    assert main(["recover", str(src), "-o", str(out), "-q"]) == 0
    after = mcap_io.recording_status(out)
    assert after["ended"] == "complete" == before["ended"] and after["started_at"] == before["started_at"]
    assert after["ended_at"] == before["ended_at"]
    assert main(["info", str(out)]) == 0
