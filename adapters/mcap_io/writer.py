"""A lean MCAP writer: chunks built in a bytearray, each written with one call when full.

It writes what the MCAP specification (mcap.dev/spec) asks of an indexed file: the magic, a Header,
Schema and Channel records in the data section (inside the chunk that is open when they are
registered, so that a file cut short still has them before their messages), Chunks each followed
by its MessageIndex records, Metadata records, DataEnd (data-section CRC 0: not computed, as the specification
allows), and a summary section (schemas, channels, Statistics, ChunkIndex and MetadataIndex records,
SummaryOffset records) closed by a Footer with the summary CRC. All integers are little-endian.

Why not ``mcap.writer.Writer``: its per-message Python work was the largest part of ``hdtfusion
align``. Here a message costs one ``struct.pack`` and two ``bytearray`` appends, and a chunk (its
records, message indexes) goes to the file in one write, so a file killed mid-way is valid up to
its last complete chunk. A closed chunk's CRC and compression run on one worker thread (zlib and
zstd release the GIL); the closed chunks queue for it, up to ``pending_bytes``, and the calling
thread writes each one, in order, once it is compressed. With one chunk allowed to wait, each full
chunk waited for the one before: ``hdtfusion align`` copies in bursts and aligns between them, and
its main thread spent as long waiting as the worker spent compressing (docs/performance.md).
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from collections import deque
from collections.abc import Iterable
from typing import Any

from .records import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
)

__all__ = ["McapWriter"]


_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_FIXED = 2 + 4 + 8 + 8


def _str(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _schema(sid: int, name: str, encoding: str, data: bytes) -> bytes:
    return _record(
        OP_SCHEMA, struct.pack("<H", sid) + _str(name) + _str(encoding) + struct.pack("<I", len(data)) + data
    )


def _map(pairs: dict[str, str]) -> bytes:
    data = b"".join(_str(k) + _str(v) for k, v in pairs.items())
    return struct.pack("<I", len(data)) + data


def _channel(cid: int, sid: int, topic: str, encoding: str, metadata: dict) -> bytes:
    body = struct.pack("<HH", cid, sid) + _str(topic) + _str(encoding) + _map(metadata)
    return _record(OP_CHANNEL, body)


def _compressor(kind: str):
    """Return the chunk compression's name in the file and its function.

    An unknown name is refused and a missing library names the extra that brings it.
    """
    from hdtfusion.errors import InputError, require

    if kind == "zstd":
        zstandard = require("zstandard", "mcap", "zstd-compressed MCAP chunks")
        return "zstd", zstandard.ZstdCompressor(level=3).compress
    if kind == "lz4":
        lz4 = require("lz4.frame", "mcap", "lz4-compressed MCAP chunks (or use compression='zstd')")
        return "lz4", lz4.compress
    if kind == "none":
        return "", None
    raise InputError(f"Expected compression in ['lz4', 'none', 'zstd'], got {kind!r}.")


class _Chunk:
    """A chunk being built: its records, message index and time range."""

    __slots__ = ("buf", "count", "end", "index", "start")

    def __init__(self) -> None:
        self.buf = bytearray()
        self.index: dict[int, array] = {}
        self.start = 1 << 64
        self.end = 0
        self.count = 0


class McapWriter:
    """Write an indexed MCAP file (the subset of ``mcap.writer.Writer`` that recordings use).

    Parameters
    ----------
    stream : binary file opened for writing
    chunk_size : int
        Uncompressed bytes after which a chunk is closed.
    compression : {"zstd", "lz4", "none"}
    pending_bytes : int
        Uncompressed bytes of closed chunks that may wait for their compression before
        :meth:`add_message` waits for the oldest. The worker thread compresses while the caller does
        other work (an aligner's window, a decode), so a burst of messages does not wait for each
        chunk in turn; :meth:`flush` writes them all.
    """

    def __init__(
        self, stream, *, chunk_size: int = 512 * 1024, compression: str = "zstd", pending_bytes: int = 32 << 20
    ) -> None:
        self._f = stream
        self._chunk_size = int(chunk_size)
        self._compression, self._compress = _compressor(compression)
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._chunk = _Chunk()
        self._message_count = 0
        self._start, self._end = 1 << 64, 0
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._offset = 0  # bytes written so far
        self._pool: Any = None  # the worker thread that compresses closed chunks, made with the first
        # closed chunks not written yet, oldest first: (chunk, future of (crc, compressed bytes))
        self._pending: deque[tuple[_Chunk, Any]] = deque()
        self._pending_bytes = 0
        self._max_pending = int(pending_bytes)

    # --- writing ----------------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._f.write(data)
        self._offset += len(data)

    def _pack(self, raw: bytearray) -> tuple[int, bytes]:
        """Compute a chunk's CRC and compress it (in the writer's worker thread).

        A chunk's CRC and compressed bytes (run in the writer's worker thread: zlib and zstd
        release the GIL, so the main thread goes on building the next chunk meanwhile).
        """
        return zlib.crc32(raw), (self._compress(raw) if self._compress is not None else bytes(raw))

    def _write_chunk(self, c: _Chunk, crc: int, data: bytes) -> None:
        # the whole chunk record and its message indexes in one write
        raw = c.buf
        head = struct.pack("<QQQI", c.start, c.end, len(raw), crc) + _str(self._compression)
        chunk_start = self._offset
        parts = [struct.pack("<BQ", OP_CHUNK, len(head) + 8 + len(data)), head, struct.pack("<Q", len(data)), data]
        chunk_length = sum(map(len, parts))
        index_start = chunk_start + chunk_length
        offsets = []
        at = index_start
        for cid, entries in c.index.items():
            if sys.byteorder != "little":  # MCAP is little-endian; array('Q') is in the machine's order
                entries = array("Q", entries)
                entries.byteswap()
            payload = entries.tobytes()
            offsets.append((cid, at))
            rec = struct.pack("<BQHI", OP_MESSAGE_INDEX, 2 + 4 + len(payload), cid, len(payload)) + payload
            parts.append(rec)
            at += len(rec)
        self._write(b"".join(parts))
        self._f.flush()
        index_length = self._offset - index_start
        offs = b"".join(struct.pack("<HQ", cid, off) for cid, off in offsets)
        self._chunk_indexes.append(
            _record(
                OP_CHUNK_INDEX,
                struct.pack("<QQQQ", c.start, c.end, chunk_start, chunk_length)
                + struct.pack("<I", len(offs))
                + offs
                + struct.pack("<Q", index_length)
                + _str(self._compression)
                + struct.pack("<QQ", len(data), len(raw)),
            )
        )

    # --- the writer's API ---------------------------------------------------------------------------
    def start(self, profile: str = "", library: str = "") -> None:
        """Write the magic and the Header record.

        Parameters
        ----------
        profile : str
            The file's profile (``ros2``).
        library : str
            The writing library's name.
        """
        self._write(MAGIC + _record(OP_HEADER, _str(profile) + _str(library)))
        self._f.flush()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema; returns its id (1, 2, ...).

        Parameters
        ----------
        name : str
            The type name.
        encoding : str
            ``ros2msg`` for ROS 2 definitions.
        data : bytes
            The definition.

        Returns
        -------
        int
            The schema's id.
        """
        sid = len(self._schemas) + 1
        rec = _schema(sid, name, encoding, bytes(data))
        self._schemas.append(rec)
        self._chunk.buf += rec
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict | None = None) -> int:
        """Add a channel; returns its id (0, 1, ...).

        Parameters
        ----------
        topic : str
            The topic.
        message_encoding : str
            ``cdr`` for ROS 2 messages.
        schema_id : int
            A registered schema (0: none).
        metadata : dict of str to str, optional
            The channel's metadata.

        Returns
        -------
        int
            The channel's id.
        """
        cid = len(self._channels)
        rec = _channel(cid, schema_id, topic, message_encoding, dict(metadata or {}))
        self._channels.append(rec)
        self._counts[cid] = 0
        self._chunk.buf += rec
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        """Append one message to the open chunk (closing it when it is full).

        Parameters
        ----------
        channel_id : int
            A registered channel.
        log_time : int
            Nanoseconds.
        data : bytes
            The serialized message.
        publish_time : int
            Nanoseconds.
        sequence : int
            The message's sequence number.
        """
        self.add_messages((channel_id,), (log_time,), (data,), (publish_time,), (sequence,))

    def add_messages(
        self,
        channel_ids: Iterable[int],
        log_times: Iterable[int],
        datas: Iterable[bytes],
        publish_times: Iterable[int],
        sequences: Iterable[int],
    ) -> None:
        """Append messages in turn, as :meth:`add_message` does each (the loop without its calls).

        Parameters
        ----------
        channel_ids, log_times, datas, publish_times, sequences : iterables of equal length
            Each message's registered channel, log time (ns), serialized bytes, publish time (ns)
            and sequence number.
        """
        pack, limit = _MESSAGE.pack, self._chunk_size
        c = self._chunk
        buf, index = c.buf, c.index
        for cid, lt, data, pt, seq in zip(channel_ids, log_times, datas, publish_times, sequences):
            idx = index.get(cid)
            if idx is None:
                idx = index[cid] = array("Q")
            idx.append(lt)
            idx.append(len(buf))
            buf += pack(OP_MESSAGE, _MESSAGE_FIXED + len(data), cid, seq, lt, pt)
            buf += data
            if lt < c.start:
                c.start = lt
            if lt > c.end:
                c.end = lt
            c.count += 1
            if len(buf) >= limit:
                self._close_chunk()
                c = self._chunk
                buf, index = c.buf, c.index

    @property
    def pending(self) -> int:
        """Messages not in the file yet: the open chunk's and those of the closed chunks waiting to be written."""
        return self._chunk.count + sum(c.count for c, _ in self._pending)

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """Write a Metadata record (a name and string pairs) between chunks, indexed in the summary.

        Parameters
        ----------
        name : str
            The record's name.
        metadata : dict of str to str
            Its pairs.
        """
        self._close_chunk()
        self._drain()
        body = _str(name) + _map(metadata)
        rec = _record(OP_METADATA, body)
        self._metadata_indexes.append(
            _record(OP_METADATA_INDEX, struct.pack("<QQ", self._offset, len(rec)) + _str(name))
        )
        self._write(rec)

    def _close_chunk(self) -> None:
        """Close the open chunk, its compression started in the worker thread.

        Close the open chunk: its compression starts in the worker thread. The closed chunks whose
        compression has finished are written, in order; the oldest is waited for only while more
        than ``pending_bytes`` wait. :meth:`flush` writes them all.
        """
        c = self._chunk
        if c.count == 0:
            return  # schema or channel records wait for the next chunk with messages
        self._chunk = _Chunk()
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-chunks")
        self._pending.append((c, self._pool.submit(self._pack, c.buf)))
        self._pending_bytes += len(c.buf)
        while self._pending and (self._pending[0][1].done() or self._pending_bytes > self._max_pending):
            self._write_oldest()

    def _drain(self) -> None:
        """Write every closed chunk, waiting for their compression."""
        while self._pending:
            self._write_oldest()

    def _write_oldest(self) -> None:
        """Write the oldest closed chunk (waiting for its compression) and count its messages."""
        c, packed = self._pending.popleft()
        self._pending_bytes -= len(c.buf)
        self._write_chunk(c, *packed.result())
        # the totals change only once the chunk's bytes are in the file
        self._message_count += c.count
        for cid, entries in c.index.items():
            self._counts[cid] += len(entries) // 2
        self._start = min(self._start, c.start)
        self._end = max(self._end, c.end)

    def flush(self) -> None:
        """Close the open chunk and write every closed one (pushed to the operating system)."""
        self._close_chunk()
        self._drain()
        self._f.flush()

    def finish(self) -> None:
        """Close the open chunk, write DataEnd, the summary and the Footer."""
        pending = self._chunk
        self._close_chunk()
        self._drain()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if pending.count == 0 and pending.buf:
            self._write(bytes(pending.buf))  # records registered after the last message
        self._write(_record(OP_DATA_END, struct.pack("<I", 0)))
        summary_start = self._offset
        groups, blobs = [], []
        at = summary_start
        for op, records in (
            (OP_SCHEMA, self._schemas),
            (OP_CHANNEL, self._channels),
            (OP_STATISTICS, [self._statistics()]),
            (OP_CHUNK_INDEX, self._chunk_indexes),
            (OP_METADATA_INDEX, self._metadata_indexes),
        ):
            if records:
                blobs.append(b"".join(records))
                groups.append((op, at, len(blobs[-1])))
                at += len(blobs[-1])
        blobs.append(b"".join(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", *g)) for g in groups))
        # the summary CRC covers the summary section and the footer up to its summary_crc field
        blobs.append(struct.pack("<BQQQ", OP_FOOTER, 8 + 8 + 4, summary_start, at))
        summary = b"".join(blobs)
        self._write(summary + struct.pack("<I", zlib.crc32(summary)) + MAGIC)
        self._f.flush()

    def _statistics(self) -> bytes:
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in self._counts.items())
        start = self._start if self._message_count else 0
        body = struct.pack(
            "<QHIIIIQQ",
            self._message_count,
            len(self._schemas),
            len(self._channels),
            0,
            len(self._metadata_indexes),
            len(self._chunk_indexes),
            start,
            self._end,
        )
        return _record(OP_STATISTICS, body + struct.pack("<I", len(counts)) + counts)
