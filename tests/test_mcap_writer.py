"""The MCAP writer against the ``mcap`` package's reader: records, indexes, summary, CRCs."""

import io
import struct
import zlib

import numpy as np
import pytest

pytest.importorskip("mcap", reason="the [mcap] extra is not installed")
from hdtfusion.adapters.mcap_io.writer import McapWriter
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

zstandard = pytest.importorskip("zstandard")


def _write(compression: str, n: int = 3000, chunk_size: int = 4096, seed: int = 0, pending_bytes: int = 32 << 20):
    rng = np.random.default_rng(seed)
    f = io.BytesIO()
    w = McapWriter(f, chunk_size=chunk_size, compression=compression, pending_bytes=pending_bytes)
    w.start(profile="ros2", library="test")
    sids = [w.register_schema(f"pkg/msg/T{k}", "ros2msg", f"int32 x{k}\n".encode()) for k in range(2)]
    cids = [w.register_channel(f"/topic{k}", "cdr", sids[k % 2], {"k": str(k)}) for k in range(3)]
    sent = []
    for i in range(n):
        cid = int(rng.integers(3))
        data = rng.bytes(int(rng.integers(0, 200)))
        t = 1_000_000_000 + 10_000 * i + int(rng.integers(0, 5000))
        w.add_message(cid, log_time=t, data=data, publish_time=t + 1, sequence=i)
        sent.append((cid, t, data, i))
        if i % 700 == 0:
            w.flush()
    late = w.register_channel("/late", "cdr", sids[0])  # registered after the last message
    w.finish()
    return f.getvalue(), sent, cids + [late]


@pytest.mark.parametrize("pending_bytes", [0, 32 << 20], ids=["each-chunk-waited", "chunks-queued"])
@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_the_mcap_reader_reads_every_message_and_the_summary(compression, pending_bytes):
    if compression == "lz4":
        pytest.importorskip("lz4")
    blob, sent, cids = _write(compression, pending_bytes=pending_bytes)
    reader = make_reader(io.BytesIO(blob), validate_crcs=True)
    summary = reader.get_summary()
    assert reader.get_header().profile == "ros2"
    stats = summary.statistics
    assert stats.message_count == len(sent) and stats.channel_count == 4 and stats.schema_count == 2
    assert stats.chunk_count == len(summary.chunk_indexes) > 10
    assert stats.message_start_time == min(s[1] for s in sent) and stats.message_end_time == max(s[1] for s in sent)
    for cid in cids[:3]:
        assert stats.channel_message_counts[cid] == sum(1 for s in sent if s[0] == cid)
    assert {c.topic for c in summary.channels.values()} == {"/topic0", "/topic1", "/topic2", "/late"}
    assert summary.channels[cids[1]].metadata == {"k": "1"}
    got = [(ch.id, m.log_time, m.data, m.sequence) for _, ch, m in reader.iter_messages(log_time_order=False)]
    assert got == sent
    # the same file read as a plain stream (what a reader does without the summary), CRCs checked
    msgs = [r for r in StreamReader(io.BytesIO(blob), validate_crcs=True).records if isinstance(r, Message)]
    assert [(m.channel_id, m.log_time, m.data) for m in msgs] == [s[:3] for s in sent]
    # the footer's summary CRC covers the summary section up to its own two offsets
    footer = blob[-8 - 29 :]
    op, length, summary_start, offsets_start, crc = struct.unpack("<BQQQI", footer[:29])
    assert op == 0x02 and length == 20 and crc == zlib.crc32(blob[summary_start : len(blob) - 8 - 4])
    assert offsets_start > summary_start


def test_chunk_and_message_indexes_point_at_their_records():
    blob, sent, _ = _write("zstd", n=800)
    f = io.BytesIO(blob)
    summary = make_reader(f).get_summary()
    seen = 0
    for ci in summary.chunk_indexes:
        f.seek(ci.chunk_start_offset)
        assert f.read(1) == b"\x06"
        f.seek(ci.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(f))
        assert ci.chunk_length == f.tell() - ci.chunk_start_offset
        assert (chunk.message_start_time, chunk.message_end_time) == (ci.message_start_time, ci.message_end_time)
        n_messages = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
        assert ci.message_index_offsets and ci.message_index_length > 0
        raw = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        entries = 0
        for cid, off in ci.message_index_offsets.items():
            f.seek(off)
            assert f.read(1) == b"\x07"
            f.seek(off + 9)
            index = MessageIndex.read(ReadDataStream(f))
            assert index.channel_id == cid
            for log_time, rec_off in index.records:
                assert raw[rec_off] == 0x05
                ch, _, lt = struct.unpack_from("<HIQ", raw, rec_off + 9)
                assert (ch, lt) == (cid, log_time)
                entries += 1
        assert entries == n_messages > 0  # every message of the chunk is indexed once
        seen += entries
    assert seen == len(sent)


def _messages(w: McapWriter, n: int, size: int = 100) -> list[tuple[int, bytes]]:
    sent = []
    for i in range(n):
        data = bytes([i % 256]) * size
        w.add_message(0, log_time=1000 + i, data=data, publish_time=1000 + i, sequence=i)
        sent.append((1000 + i, data))
    return sent


class _HeldPool:
    """The writer's compression thread, standing still: a task runs only when the test releases it,
    or when the writer waits for its result (``waits`` records the bytes queued at each wait; with
    ``refuse`` a wait is an error instead)."""

    def __init__(self, writer: McapWriter, refuse: bool = False) -> None:
        self.writer, self.refuse, self.waits, self.tasks = writer, refuse, [], []

    def submit(self, fn, *args):
        from concurrent.futures import Future

        pool = self

        class Held(Future):
            def result(self, timeout=None):
                if not self.done():
                    if pool.refuse:
                        raise AssertionError("the writer waited for a compression")
                    # the bytes queued when the writer chose to wait (this chunk taken off already)
                    pool.waits.append(pool.writer._pending_bytes + len(args[0]))
                    self.set_result(fn(*args))
                return super().result(timeout)

        fut = Held()
        self.tasks.append((fut, fn, args))
        return fut

    def release(self) -> None:
        for fut, fn, args in self.tasks:
            if not fut.done():
                fut.set_result(fn(*args))

    def shutdown(self, wait: bool = True) -> None:
        self.release()


def _held_writer(pending_bytes: int, refuse: bool = False) -> tuple[io.BytesIO, McapWriter, _HeldPool]:
    f = io.BytesIO()
    w = McapWriter(f, chunk_size=1024, compression="zstd", pending_bytes=pending_bytes)
    w._pool = pool = _HeldPool(w, refuse)
    w.start()
    w.register_channel("/t", "cdr", w.register_schema("pkg/msg/T", "ros2msg", b"int32 x\n"))
    return f, w, pool


def test_closed_chunks_wait_for_their_compression_without_holding_up_the_writer():
    """While no compression finishes, closing more chunks goes on (a wait would be an error here)."""
    f, w, pool = _held_writer(1 << 20, refuse=True)
    sent = _messages(w, 200)
    assert w.pending == 200 and len(w._pending) >= 15  # 25 chunks of 1 KB (8 messages each), none written
    assert len(f.getvalue()) < 200  # the magic and the header only
    pool.release()
    w.finish()
    got = [(m.log_time, m.data) for _, _, m in make_reader(io.BytesIO(f.getvalue())).iter_messages()]
    assert got == sent


def test_the_chunks_waiting_for_compression_stay_under_pending_bytes():
    """No compression finishes by itself: the writer waits for the oldest only when more than
    ``pending_bytes`` wait, and the queue never holds more."""
    limit = 4 * 1024
    f, w, pool = _held_writer(limit)
    for i in range(600):
        w.add_message(0, log_time=1000 + i, data=bytes(100), publish_time=1000 + i, sequence=i)
        assert w._pending_bytes <= limit
    assert pool.waits and all(queued > limit for queued in pool.waits)
    w.finish()
    assert sum(1 for _ in make_reader(io.BytesIO(f.getvalue())).iter_messages()) == 600


def test_a_file_cut_short_is_readable_up_to_its_last_complete_chunk():
    blob, sent, _ = _write("zstd", n=2000)
    cut = blob[: len(blob) // 2]
    got = []
    with pytest.raises(McapError):  # the stream reader stops at the record the cut went through
        for r in StreamReader(io.BytesIO(cut)).records:
            if isinstance(r, Message):
                got.append((r.channel_id, r.log_time, r.data))
    assert 0 < len(got) < len(sent) and got == [s[:3] for s in sent[: len(got)]]


def test_recorder_flush_returns_once_the_chunk_is_on_disk(tmp_path):
    from hdtfusion.adapters.mcap_io import Recorder

    import hdtfusion as hf

    path = tmp_path / "open.mcap"
    with Recorder(path) as rec:
        for k in range(50):
            rec.write_skeleton("/s", hf.Skeleton([1, 2], [[0, 0, k], [0, 1, k]], stamp=1000.0 + k, frame_id="f"))
        rec.flush()
        # the file is still open: read what is on disk as a plain stream
        msgs = []
        with open(path, "rb") as f, pytest.raises(EndOfFile):  # no summary and footer yet
            for r in StreamReader(f, validate_crcs=True).records:
                if isinstance(r, Message):
                    msgs.append(r)
        assert len(msgs) == 50 and msgs[-1].log_time == 1_049_000_000_000
