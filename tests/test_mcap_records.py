"""Reading MCAP files from the specification: every layout the mcap package's writer makes, files cut
short, corrupted chunks (CRC), malformed records."""

import itertools
import struct
import warnings

import numpy as np
import pytest

import hdtfusion as hf

pytest.importorskip("zstandard", reason="the [mcap] extra is not installed")
from hdtfusion.adapters import mcap_io
from hdtfusion.adapters.mcap_io import messages as M
from mcap.writer import CompressionType, IndexType, Writer

SKEL = M.ROS_NAMES["StampedSkeleton"]
N = 120


def _write(path, **options):
    """Two skeleton topics, an attachment, metadata, and messages out of log-time order."""
    rng = np.random.default_rng(0)
    with open(path, "wb") as f:
        w = Writer(f, **options)
        w.start(profile="ros2", library="test")
        sid = w.register_schema(SKEL, "ros2msg", M.schema_for(SKEL))
        k_id = w.register_channel("/k", "cdr", sid)
        x_id = w.register_channel("/x", "cdr", sid)
        w.add_attachment(1, 1, "notes.txt", "text/plain", b"hello")
        w.add_metadata("lab", {"room": "B"})
        order = np.arange(N)
        order[10:20] = order[10:20][::-1]
        for k in order.tolist():
            s = 1000.0 + k / 30
            d = M.encode_stamped_skeleton(s, "cam", np.arange(32), rng.normal(size=(32, 3)), None, 0)
            w.add_message(k_id, int(s * 1e9), d, int(s * 1e9), sequence=k)
            d = M.encode_stamped_skeleton(s, "xsens", np.arange(1, 24), rng.normal(size=(23, 3)), None, 0)
            w.add_message(x_id, int(s * 1e9), d, int(s * 1e9), sequence=k)
        w.finish()


OPTION_NAMES = (
    "compression",
    "use_chunking",
    "index_types",
    "repeat_channels",
    "use_statistics",
    "use_summary_offsets",
)
CHOICES = (
    list(CompressionType),
    (True, False),
    (IndexType.ALL, IndexType.NONE),
    (True, False),
    (True, False),
    (True, False),
)
# compression only applies to chunks
LAYOUTS = [dict(zip(OPTION_NAMES, c)) for c in itertools.product(*CHOICES) if c[1] or c[0] == CompressionType.NONE]


def _layout_id(options: dict) -> str:
    return "-".join(f"{k[:6]}={getattr(v, 'name', v)}" for k, v in options.items())


@pytest.mark.parametrize("options", LAYOUTS, ids=_layout_id)
def test_every_layout_of_the_mcap_writer_is_read(tmp_path, options):
    path = tmp_path / "f.mcap"
    _write(path, chunk_size=2048, repeat_schemas=options["repeat_channels"], **options)
    stamps = [s.stamp for s in mcap_io.read_skeletons(path, "/k")]
    assert len(stamps) == N
    np.testing.assert_allclose(sorted(stamps), [1000.0 + k / 30 for k in range(N)], atol=1e-6)
    assert stamps[10:20] == sorted(stamps[10:20], reverse=True)  # file order, as recorded
    counts = {t.topic: t.count for t in mcap_io.topics(path, time_ranges=False)}
    assert counts == {"/k": N, "/x": N}
    assert mcap_io.guess_skeleton_topics(path) == ("/k", "/x")
    # cut short: read up to the last complete record, with a warning
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size * 2 // 3])
    with pytest.warns(RuntimeWarning, match="truncated"):
        part = list(mcap_io.read_skeletons(cut, "/k"))
    assert 0 < len(part) < N and [s.stamp for s in part] == stamps[: len(part)]


def _flip_a_byte_in_the_second_chunk(path):
    from hdtfusion.adapters.mcap_io.records import read_summary

    with open(path, "rb") as f:
        f.seek(0, 2)
        summary = read_summary(f, f.tell(), str(path))
    at, length, _ = summary.chunks[1]
    raw = bytearray(path.read_bytes())
    raw[at + length - 40] ^= 0x80  # inside the (uncompressed) chunk's messages
    path.write_bytes(bytes(raw))
    return at


def test_a_corrupted_chunk_is_named_and_skipped_never_read_silently(tmp_path):
    path = tmp_path / "r.mcap"
    rng = np.random.default_rng(1)
    with mcap_io.Recorder(path, chunk_size=4096, compression="none") as rec:
        for k in range(300):
            rec.write_skeleton("/s", hf.Skeleton(np.arange(23), rng.normal(size=(23, 3)), 1000.0 + k, "xsens"))
    good = list(mcap_io.read_skeletons(path, "/s"))
    at = _flip_a_byte_in_the_second_chunk(path)
    with pytest.warns(RuntimeWarning, match=rf"record at byte {at}: the chunk's CRC does not match"):
        back = list(mcap_io.read_skeletons(path, "/s"))
    assert len(back) < len(good)
    kept = {s.stamp: s for s in back}
    for s in good:  # every skeleton read back is one that was written, unchanged
        if s.stamp in kept:
            np.testing.assert_array_equal(kept[s.stamp].positions, s.positions)
    with pytest.raises(mcap_io.RecordingError, match="CRC does not match"):
        list(mcap_io.iter_raw(path, strict=True))


def test_malformed_records_raise_our_error_with_the_offset(tmp_path):
    path = tmp_path / "m.mcap"
    _write(path, use_chunking=False)  # records at the top level: no chunk CRC to catch the damage
    raw = bytearray(path.read_bytes())
    i = raw.index(b"/k") - 4  # the data section's Channel record: a topic length past its record
    raw[i : i + 4] = (10_000).to_bytes(4, "little")
    path.write_bytes(bytes(raw))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(mcap_io.RecordingError, match=r"record at byte \d+: a field runs past the end"):
            list(mcap_io.iter_raw(path))


def test_a_message_for_an_undefined_channel_is_our_error(tmp_path):
    import io
    import struct

    buf = io.BytesIO()
    buf.write(b"\x89MCAP0\r\n")
    body = struct.pack("<HIQQ", 7, 0, 1, 1) + b"x"
    buf.write(struct.pack("<BQ", 0x05, len(body)) + body)
    path = tmp_path / "u.mcap"
    path.write_bytes(buf.getvalue())
    with pytest.raises(mcap_io.RecordingError, match="channel 7"):
        list(mcap_io.iter_raw(path))


@pytest.mark.parametrize(
    "schema",
    [
        b"\xff\xfe not utf-8",
        b"std_msgs/Header header\nint32 id\nbuiltin_interfaces/Time source_time\n",  # a renamed field
        b"this is not a message definition at all {[(",
    ],
)
def test_foreign_schemas_give_our_errors(tmp_path, schema):
    path = tmp_path / "s.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        sid = w.register_schema(SKEL, "ros2msg", schema)
        cid = w.register_channel("/k", "cdr", sid)
        d = M.encode_stamped_skeleton(1.0, "cam", np.arange(32), np.zeros((32, 3)), None, 0)
        w.add_message(cid, 1, d, 1)
        w.finish()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            list(mcap_io.read_skeletons(path, "/k"))
        except hf.HdtfusionError:
            pass


def test_a_tf_topic_without_a_schema_is_our_error(tmp_path):
    path = tmp_path / "tf.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        cid = w.register_channel("/tf_static", "cdr", 0)
        w.add_message(cid, 1, b"\x00\x01\x00\x00", 1)
        w.finish()
    with pytest.raises(mcap_io.RecordingError, match="no schema"):
        mcap_io.read_frame_tree(path)


def test_a_joint_that_is_not_a_position_is_read_as_missing_with_a_warning(tmp_path):
    """A foreign or damaged recording's joints at an infinity or 1e300 m (our writer leaves such
    joints out; another need not): the series reads them as missing joints, as NaN, and says how
    many in one warning, so the jobs that read it (align, wellbeing, the workcell) go on."""
    path = tmp_path / "odd.mcap"
    pos = np.arange(69, dtype=float).reshape(23, 3) / 100 + 0.25
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        cid = w.register_channel("/x", "cdr", w.register_schema(SKEL, "ros2msg", M.schema_for(SKEL)))
        for k, (row, value) in enumerate([(None, 0.0), (4, np.inf), (7, -1e300), (None, 0.0)]):
            p = pos.copy()
            data = M.encode_stamped_skeleton(10.0 + k, "xsens", np.arange(1, 24), p, None, 0)
            if row is not None:  # the joint's x patched in the bytes, past what our encoder would write
                data = data.replace(struct.pack("<d", p[row, 0]), struct.pack("<d", value), 1)
            w.add_message(cid, int((10 + k) * 1e9), data, int((10 + k) * 1e9), sequence=k)
        w.finish()
    with pytest.warns(RuntimeWarning, match=r"/x: 2 joint position\(s\) held an infinity or a value beyond"):
        series = mcap_io.read_skeleton_series(path, "/x")
    col = {int(j): c for c, j in enumerate(series.ids)}
    assert np.isnan(series.positions[1, col[5]]).all() and np.isnan(series.positions[2, col[8]]).all()
    assert np.isfinite(series.positions[[0, 3]]).all() and np.isfinite(np.delete(series.positions[1], col[5], 0)).all()


def _record(op, body):
    return bytes([op]) + struct.pack("<Q", len(body)) + body


def _string(s):
    return struct.pack("<I", len(s)) + s.encode()


def _one_chunk_file(path, compression, compressed, stated):
    """An MCAP file with a header, one chunk of ``compressed`` bytes stating ``stated``, and no summary."""
    from hdtfusion.adapters.mcap_io.records import MAGIC

    chunk = struct.pack("<QQQI", 0, 0, stated, 0) + _string(compression) + struct.pack("<Q", len(compressed))
    header = _string("ros2") + _string("test")
    path.write_bytes(MAGIC + _record(0x01, header) + _record(0x06, chunk + compressed) + _record(0x0F, b"\0" * 4))


@pytest.mark.parametrize(
    ("compression", "stated", "says"),
    [
        ("zstd", 1 << 30, "more than 134,217,728"),  # within the old 1 GiB cap: 69 s and 1.08 GB
        ("zstd", 100 << 20, "more than 1000 times its size"),
        ("lz4", 100, "decompressed to more than the 100 it states"),  # lz4 was not bounded at all
        ("zstd", 100, "decompressed to more than the 100 it states"),
    ],
)
def test_a_decompression_bomb_costs_nothing(tmp_path, compression, stated, says):
    """A chunk that states more than a recording holds, or more than its bytes could honestly hold,
    is refused before it is decompressed; one that holds more than it states is read only to one
    byte past it (the peak memory of reading it stays under 8 MB)."""
    import tracemalloc

    import lz4.frame
    import zstandard

    zeros = b"\0" * (64 << 20)
    data = zstandard.ZstdCompressor(level=3).compress(zeros) if compression == "zstd" else lz4.frame.compress(zeros)
    path = tmp_path / "bomb.mcap"
    _one_chunk_file(path, compression, data, stated)
    tracemalloc.start()
    try:
        with pytest.raises(mcap_io.RecordingError, match=says):
            list(mcap_io.iter_raw(path, strict=True))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < len(data) + (8 << 20)
