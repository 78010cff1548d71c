"""Reading MCAP files record by record, from the specification (mcap.dev/spec), for any valid layout.

An MCAP file is the magic (the bytes ``89 4D 43 41 50 30 0D 0A``: 0x89, ``MCAP0``, CR, LF), a
Header record, the data section (Schema, Channel, Message, Chunk, MessageIndex, Attachment,
Metadata records in any order), DataEnd, an optional
summary section (copies of schemas and channels, Statistics, ChunkIndex, AttachmentIndex,
MetadataIndex, SummaryOffset records), a Footer and the magic again. A record is an opcode (u8),
a length (u64) and that many bytes; integers are little-endian, strings and byte arrays are
prefixed by a u32 length, maps by a u32 byte length.

:func:`read_file` walks the data section in file order, so it reads every layout the
specification allows: chunked or not, any compression hdtfusion has a decompressor for (zstd, lz4,
none), with or without a summary, statistics, indexes or summary offsets, schemas and channels that
appear only in the data section, messages out of log-time order, attachments and metadata, and a
file cut short (read up to its last complete record). The summary, when it is there and its CRC
holds, is only used to skip the chunks that hold none of the wanted channels.

Everything is checked against the bytes that are there before it is used: a length that runs past
the end of the file is a cut-short file, not an allocation; a chunk's CRC is checked when it has
one (a mismatch is a warning that names the chunk, which is skipped, or with ``strict`` an error);
malformed records raise :class:`~hdtfusion.adapters.mcap_io.RecordingError` with the file and the
offset.
"""

from __future__ import annotations

import io
import logging
import os
import struct
import warnings
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, BinaryIO, NamedTuple

from hdtfusion.errors import HdtfusionError, require

from .errors import McapFormatError

log = logging.getLogger(__name__)

__all__ = [
    "MAGIC",
    "Channel",
    "Cursor",
    "FileSummary",
    "McapFormatError",
    "Message",
    "Schema",
    "read_file",
    "read_summary",
]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS = 0x07, 0x08, 0x09, 0x0A, 0x0B
OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F

#: The largest chunk hdtfusion decompresses (its uncompressed size, as the chunk states it). Writers
#: close chunks at a few megabytes (hdtfusion at 512 KiB, the mcap CLI at 4 MiB, rosbag2 at 768 KiB).
MAX_CHUNK_BYTES = 1 << 27
#: The most a chunk may expand (its stated size over its compressed size, beyond the first MiB):
#: recordings compress 2-20 times, a zero-filled chunk a few thousand; a 33 KB chunk stating
#: 1 GiB cost 69 s and 1.08 GB before it was found out.
MAX_CHUNK_RATIO = 1000
#: Decompressed a block at a time, so that memory follows what the chunk really holds.
_BLOCK = 1 << 20
_SIZES = struct.Struct("<QQ")
#: How many chunks with a bad CRC are named one by one before they are only counted.
_WARN_LIMIT = 5


class Schema(NamedTuple):
    """An MCAP Schema record."""

    id: int
    name: str
    encoding: str
    data: bytes


class Channel(NamedTuple):
    """An MCAP Channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class Message(NamedTuple):
    """An MCAP Message record (``data`` a view into its chunk)."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class FileSummary:
    """What the summary section says (all empty when the file has none or it is damaged)."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    #: (chunk start offset, chunk record length, channel ids with messages in it, or None if unknown)
    chunks: list[tuple[int, int, frozenset[int] | None]] = field(default_factory=list)
    #: channel id -> message count (from Statistics), None without Statistics
    counts: dict[int, int] | None = None
    #: (first, last) log time of the file's messages in ns (from Statistics), None without them
    span: tuple[int, int] | None = None
    #: metadata name -> (offset, length) of its Metadata record
    metadata: dict[str, tuple[int, int]] = field(default_factory=dict)
    #: per chunk (in the order of ``chunks``' index records): compression, compressed and uncompressed size
    chunk_sizes: list[tuple[str, int, int]] = field(default_factory=list)
    present: bool = False


class Cursor:
    """A cursor over one record's bytes; every read is checked against the end."""

    __slots__ = ("at", "b", "end", "where")

    def __init__(self, b: bytes | memoryview, where: str) -> None:
        self.b, self.at, self.end, self.where = b, 0, len(b), where

    def _need(self, n: int) -> None:
        if n < 0 or self.at + n > self.end:
            raise McapFormatError(f"{self.where}: a field runs past the end of its record")

    def unpack(self, fmt: struct.Struct) -> tuple:
        """Read a packed struct.

        Parameters
        ----------
        fmt : struct.Struct
            The layout.

        Returns
        -------
        tuple
            The values.
        """
        self._need(fmt.size)
        v = fmt.unpack_from(self.b, self.at)
        self.at += fmt.size
        return v

    def raw(self, n: int) -> bytes:
        """Read ``n`` bytes.

        Parameters
        ----------
        n : int
            The count.

        Returns
        -------
        bytes
            The bytes.
        """
        self._need(n)
        v = bytes(self.b[self.at : self.at + n])
        self.at += n
        return v

    def prefixed(self) -> bytes:
        """Read bytes prefixed by their ``uint32`` length.

        Returns
        -------
        bytes
            The bytes.
        """
        (n,) = self.unpack(_U32)
        return self.raw(n)

    def string(self) -> str:
        """Read a length-prefixed UTF-8 string.

        Returns
        -------
        str
            The string.
        """
        data = self.prefixed()
        try:
            return data.decode()
        except UnicodeDecodeError:
            raise McapFormatError(f"{self.where}: a string is not UTF-8 ({data[:32].hex(' ')})") from None

    def map(self) -> dict[str, str]:
        """Read a length-prefixed map of strings to strings.

        Returns
        -------
        dict of str to str
            The map.
        """
        (n,) = self.unpack(_U32)
        self._need(n)
        stop = self.at + n
        out = {}
        while self.at < stop:
            k = self.string()
            out[k] = self.string()
        if self.at != stop:
            raise McapFormatError(f"{self.where}: a map runs past its stated length")
        return out


_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_HEAD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK = struct.Struct("<QQQI")
_CHANNEL_HEAD = struct.Struct("<HH")


def _schema(body: bytes | memoryview, where: str) -> Schema:
    c = Cursor(body, where)
    (sid,) = c.unpack(_U16)
    return Schema(sid, c.string(), c.string(), c.prefixed())


def _channel(body: bytes | memoryview, where: str) -> Channel:
    c = Cursor(body, where)
    cid, sid = c.unpack(_CHANNEL_HEAD)
    return Channel(cid, sid, c.string(), c.string(), c.map())


def _message(body: bytes | memoryview, where: str) -> Message:
    if len(body) < _MESSAGE.size:
        raise McapFormatError(f"{where}: a Message record of {len(body)} bytes is too short")
    cid, seq, lt, pt = _MESSAGE.unpack_from(body, 0)
    return Message(cid, seq, lt, pt, bytes(body[_MESSAGE.size :]))


def _decompress(kind: str, data: bytes, size: int, where: str) -> bytes:
    """Return a chunk's records, decompressed within the size it states (and a bounded ratio)."""
    if kind == "":
        if len(data) != size:
            raise McapFormatError(f"{where}: an uncompressed chunk of {len(data)} bytes says it holds {size}")
        return data
    if size > MAX_CHUNK_BYTES:
        raise McapFormatError(f"{where}: a chunk says it holds {size:,} bytes (more than {MAX_CHUNK_BYTES:,})")
    if size > _BLOCK and size > MAX_CHUNK_RATIO * len(data):
        raise McapFormatError(
            f"{where}: a chunk of {len(data):,} compressed bytes says it holds {size:,} "
            f"(more than {MAX_CHUNK_RATIO} times its size: not a recording's data)"
        )
    try:
        if kind == "zstd":
            zstandard = require("zstandard", "mcap", "reading zstd-compressed MCAP chunks")
            reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
        elif kind == "lz4":
            lz4 = require("lz4.frame", "mcap", "reading lz4-compressed MCAP chunks")
            reader = lz4.LZ4FrameFile(io.BytesIO(data), mode="rb")
        else:
            raise McapFormatError(f"{where}: unknown chunk compression {kind!r}")
        out = _read_at_most(reader, size + 1)  # one byte more: a chunk that holds more is found out
    except HdtfusionError:
        raise
    except Exception as exc:  # the decompressor's own error types: damaged bytes
        raise _CrcError(f"{where}: the chunk does not decompress ({type(exc).__name__}: {exc})") from None
    if len(out) != size:
        more = "more than" if len(out) > size else f"{len(out)} bytes, not"
        raise _CrcError(f"{where}: the chunk decompressed to {more} the {size} it states")
    return out


def _read_at_most(reader: Any, limit: int) -> bytes:
    """Read up to ``limit`` bytes from a decompressing reader, a block at a time."""
    parts, n = [], 0
    with reader:
        while n < limit:
            block = reader.read(min(_BLOCK, limit - n))
            if not block:
                break
            parts.append(block)
            n += len(block)
    return b"".join(parts)


def _records(buf: bytes | memoryview, where: str) -> Iterator[tuple[int, int, memoryview]]:
    """``(opcode, offset, body)`` of the records in a buffer (a chunk's records).

    A record that runs past the end raises :class:`McapFormatError`.
    """
    view = memoryview(buf)
    at, end = 0, len(view)
    while at < end:
        if at + 9 > end:
            raise McapFormatError(f"{where}: a record header is cut at byte {at}")
        op, n = _HEAD.unpack_from(view, at)
        if n > end - at - 9:
            raise McapFormatError(f"{where}: a record at byte {at} says {n:,} bytes but {end - at - 9:,} remain")
        yield op, at, view[at + 9 : at + 9 + n]
        at += 9 + n


#: The summaries read lately, by file identity (device, inode, size, modification time, and the footer,
#: with the summary's offset and CRC, for a file written again within the clock's resolution): a job that
#: opens one recording several times (its topics, then each topic's first message, then a pass)
#: parses its summary section once. Callers copy what they change.
_SUMMARIES: dict[tuple, FileSummary] = {}


def read_summary(f: BinaryIO, size: int, path: str) -> FileSummary:
    """Return the summary section of an MCAP file, or an empty summary when it cannot be trusted.

    It is read when the file ends with a valid Footer and magic and the summary CRC (when set)
    holds; a damaged summary is logged and gives an empty :class:`FileSummary` (never an error).
    The same file, unchanged, gives the summary it gave last (a shared object: not to be changed).

    Parameters
    ----------
    f : binary file
        The open file, seekable.
    size : int
        Its size in bytes.
    path : str
        Its name, for the log.

    Returns
    -------
    FileSummary
        The schemas, channels, chunk indexes, counts and metadata indexes the summary holds.
    """
    try:
        st = os.fstat(f.fileno())
    except (AttributeError, OSError, ValueError):  # not a file of the file system (an in-memory buffer)
        return _read_summary(f, size, path)
    f.seek(max(0, size - len(MAGIC) - 29))
    key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, size, f.read(29 + len(MAGIC)))  # and its footer
    got = _SUMMARIES.get(key)
    if got is None:
        got = _read_summary(f, size, path)
        if len(_SUMMARIES) >= 8:
            _SUMMARIES.pop(next(iter(_SUMMARIES)))
        _SUMMARIES[key] = got
    return got


def _read_summary(f: BinaryIO, size: int, path: str) -> FileSummary:
    out = FileSummary()
    if size < 2 * len(MAGIC) + 9 + 20:
        return out
    f.seek(size - len(MAGIC) - 29)
    tail = f.read(29 + len(MAGIC))
    if tail[-len(MAGIC) :] != MAGIC or tail[0] != OP_FOOTER or _U64.unpack_from(tail, 1)[0] != 20:
        return out
    start, _offsets, crc = struct.unpack_from("<QQI", tail, 9)
    footer_at = size - len(MAGIC) - 29
    if start == 0:
        out.present = True  # a footer that says there is no summary
        return out
    if not len(MAGIC) < start <= footer_at:
        return out
    f.seek(start)
    section = f.read(footer_at - start)
    if crc != 0 and zlib.crc32(tail[:25], zlib.crc32(section)) != crc:
        log.warning("%s: the summary CRC does not match; reading the data section alone", path)
        return out
    try:
        indexed: list[tuple[int, int, frozenset[int] | None]] = []
        for op, at, body in _records(section, f"{path}, summary"):
            _summary_record(out, indexed, op, body, f"{path}, summary at byte {start + at}")
        out.chunks = sorted(indexed)
        out.present = True
    except McapFormatError as exc:
        log.warning("%s: the summary is damaged (%s); reading the data section alone", path, exc)
        return FileSummary()
    return out


def _summary_record(out: FileSummary, indexed: list, op: int, body: memoryview, where: str) -> None:
    """One record of the summary section into ``out`` (chunk indexes into ``indexed``)."""
    if op == OP_SCHEMA:
        s = _schema(body, where)
        out.schemas[s.id] = s
    elif op == OP_CHANNEL:
        ch = _channel(body, where)
        out.channels[ch.id] = ch
    elif op == OP_CHUNK_INDEX:
        c = Cursor(body, where)
        _s, _e, chunk_at, chunk_len = c.unpack(struct.Struct("<QQQQ"))
        (n,) = c.unpack(_U32)
        if n % 10:
            raise McapFormatError(f"{where}: a chunk index's offsets take {n} bytes")
        ids = set()
        for _ in range(n // 10):
            ids.add(c.unpack(_U16)[0])
            c.unpack(_U64)  # the offset of that channel's MessageIndex record
        indexed.append((chunk_at, chunk_len, frozenset(ids) if n else None))
        c.unpack(_U64)  # the length of the chunk's MessageIndex records
        compression = c.string()
        packed, unpacked = c.unpack(_SIZES)
        out.chunk_sizes.append((compression or "none", packed, unpacked))
    elif op == OP_STATISTICS:
        c = Cursor(body, where)
        count, *_, first, last = c.unpack(struct.Struct("<QHIIIIQQ"))
        out.span = (first, last) if count else None
        (n,) = c.unpack(_U32)
        counts = {}
        for _ in range(n // 10):
            (cid,) = c.unpack(_U16)
            (k,) = c.unpack(_U64)
            counts[cid] = k
        out.counts = counts
    elif op == OP_METADATA_INDEX:
        c = Cursor(body, where)
        m_at, m_len = c.unpack(struct.Struct("<QQ"))
        out.metadata[c.string()] = (m_at, m_len)


def read_file(
    f: BinaryIO,
    path: str,
    *,
    topics: set[str] | None = None,
    strict: bool = False,
    warn: bool = True,
    on_metadata: Callable[[str, dict], object] | None = None,
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Yield the messages of an MCAP file in file order, as ``(schema or None, channel, message)``.

    A file cut short is read up to its last complete record, with a warning. A chunk whose CRC does
    not match is skipped with a warning naming it, or raises with ``strict``.

    Parameters
    ----------
    f : binary file
        The open file, seekable.
    path : str
        Its name, for errors and warnings.
    topics : set of str, optional
        Keep only these topics (chunks that hold none of them are skipped when the summary says so).
    strict : bool
        Raise on a damaged chunk instead of skipping it.
    warn : bool
        Warn of skipped chunks and of a file cut short.
    on_metadata : callable, optional
        ``on_metadata(name, mapping)``, called for each Metadata record.

    Raises
    ------
    McapFormatError
        For a file without the magic and for malformed records.
    """
    f.seek(0, 2)
    size = f.tell()
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        raise McapFormatError(f"{path}: not an MCAP file (no magic)")
    reader = _FileReader(path, read_summary(f, size, path), topics, strict, warn, on_metadata)
    yield from reader.messages(f, size)
    if reader.bad_crc > _WARN_LIMIT and warn:
        warnings.warn(
            f"{path}: {reader.bad_crc} chunks in all had a bad CRC and were skipped", RuntimeWarning, stacklevel=2
        )
    if not reader.complete and warn:
        warnings.warn(
            f"{path} is truncated or damaged (killed while it was written?): read {reader.n_messages} messages up "
            "to its last complete record",
            RuntimeWarning,
            stacklevel=2,
        )


class _FileReader:
    """The state of one pass over an MCAP file: the definitions seen so far and the topics kept."""

    def __init__(
        self, path: str, summary: FileSummary, topics: set[str] | None, strict: bool, warn: bool, on_metadata
    ) -> None:
        self.path = path
        self.warn = warn
        self.schemas: dict[int, Schema] = dict(summary.schemas)
        self.channels: dict[int, Channel] = dict(summary.channels)
        self.topics = topics
        self.strict = strict
        self.on_metadata = on_metadata
        # chunk offset -> its channels, when the summary names them all (so a skipped chunk hides no
        # channel definition that is not in the summary already)
        self.skippable: dict[int, frozenset[int]] = {}
        self.wanted: set[int] | None = None
        if topics is not None:
            self.wanted = {cid for cid, ch in self.channels.items() if ch.topic in topics}
            for at, _n, ids in summary.chunks:
                if ids is not None and ids <= self.channels.keys():
                    self.skippable[at] = ids
        self.bad_crc = 0
        self.n_messages = 0
        self.complete = False

    def messages(self, f: BinaryIO, size: int) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """Yield the data section's records in file order, up to the DataEnd, the Footer or the cut."""
        at = len(MAGIC)
        f.seek(at)
        while True:
            head = f.read(9)
            if len(head) < 9:
                return  # cut short (or no DataEnd/Footer)
            op, n = _HEAD.unpack(head)
            if op == OP_FOOTER or (op == OP_DATA_END and n <= size - at - 9):
                self.complete = True
                return
            if n > size - at - 9:
                return  # a record cut short: the file ends inside it
            if op == OP_CHUNK and self._skips(at):
                f.seek(at + 9 + n)
            else:
                yield from self._record(op, f.read(n), f"{self.path}, record at byte {at}")
            at += 9 + n

    def _skips(self, at: int) -> bool:
        """Whether the chunk at ``at`` holds none of the kept topics, by the summary."""
        return at in self.skippable and self.wanted is not None and not (self.skippable[at] & self.wanted)

    def _define(self, op: int, body: bytes | memoryview, where: str) -> None:
        """Read a Schema or Channel record into the definitions."""
        if op == OP_SCHEMA:
            s = _schema(body, where)
            self.schemas[s.id] = s
            return
        ch = _channel(body, where)
        self.channels[ch.id] = ch
        if self.wanted is not None and ch.topic in self.topics:  # type: ignore[operator]
            self.wanted.add(ch.id)

    def _record(self, op: int, body: bytes, where: str) -> Iterator[tuple[Schema | None, Channel, Message]]:
        if op in (OP_SCHEMA, OP_CHANNEL):
            self._define(op, body, where)
        elif op == OP_MESSAGE:
            m = _message(body, where)
            ch = self.channels.get(m.channel_id)
            if ch is None:
                raise McapFormatError(f"{where}: a message refers to channel {m.channel_id}, which is not defined")
            if self.topics is None or ch.topic in self.topics:
                self.n_messages += 1
                yield (self.schemas.get(ch.schema_id) if ch.schema_id else None), ch, m
        elif op == OP_CHUNK:
            raw = self._chunk(body, where)
            if raw is not None:
                yield from self._chunk_messages(raw, where)
        elif op == OP_METADATA and self.on_metadata is not None:
            c = Cursor(body, where)
            self.on_metadata(c.string(), c.map())

    def _chunk(self, body: bytes, where: str) -> bytes | None:
        """Return a chunk's records, decompressed and checked; None for a damaged chunk that is skipped."""
        c = Cursor(body, where)
        _start, _end, raw_size, crc = c.unpack(_CHUNK)
        kind = c.string()
        (clen,) = c.unpack(_U64)
        data = c.raw(clen)
        try:
            raw = _decompress(kind, data, raw_size, where)
            if crc != 0 and zlib.crc32(raw) != crc:
                got = zlib.crc32(raw)
                raise _CrcError(f"{where}: the chunk's CRC does not match (stored {crc:08x}, computed {got:08x})")
        except _CrcError as exc:
            if self.strict:
                raise McapFormatError(str(exc)) from None
            self.bad_crc += 1
            if self.warn and self.bad_crc <= _WARN_LIMIT:
                warnings.warn(f"{exc}; the chunk is skipped", RuntimeWarning, stacklevel=4)
            return None
        return raw

    def _chunk_messages(self, raw: bytes, where: str) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """Yield the messages of a chunk, parsed in place (the hot loop of every reader)."""
        r_at, r_end = 0, len(raw)
        unpack_head, unpack_msg = _HEAD.unpack_from, _MESSAGE.unpack_from
        channels, schemas, topics = self.channels, self.schemas, self.topics
        while r_at < r_end:
            if r_at + 9 > r_end:
                raise McapFormatError(f"{where}: a record header is cut at chunk byte {r_at}")
            rop, rn = unpack_head(raw, r_at)
            body_at = r_at + 9
            if rn > r_end - body_at:
                raise McapFormatError(f"{where}: a record at chunk byte {r_at} runs past the chunk")
            if rop == OP_MESSAGE:
                if rn < _MESSAGE.size:
                    raise McapFormatError(f"{where}: a Message record at chunk byte {r_at} is too short")
                cid, seq, lt, pt = unpack_msg(raw, body_at)
                known = channels.get(cid)
                if known is None:
                    raise McapFormatError(f"{where}: a message refers to channel {cid}, which is not defined")
                if topics is None or known.topic in topics:
                    self.n_messages += 1
                    m = Message(cid, seq, lt, pt, raw[body_at + _MESSAGE.size : body_at + rn])
                    yield (schemas.get(known.schema_id) if known.schema_id else None), known, m
            elif rop in (OP_SCHEMA, OP_CHANNEL):
                self._define(rop, raw[body_at : body_at + rn], f"{where}, chunk byte {r_at}")
            r_at = body_at + rn


class _CrcError(Exception):
    """A damaged chunk (bad CRC, or bytes that do not decompress).

    Skipped with a warning, or an error with ``strict``.
    """
