"""LabRecorder's XDF files in (extra ``xdf``: ``pyxdf``).

- :func:`read_xdf` loads every stream, with pyxdf's clock synchronisation (each stream's
  ClockOffset chunks map its sender's LSL clock onto the recorder's) and its de-jittering of
  regular streams. When a stream carries hdtfusion's ``unix_minus_lsl_clock_s`` (every outlet of a
  live session does), the recorder's clock is mapped onto Unix time through it, and so are the other
  streams: the whole file then shares the host clock of hdtfusion's recordings.
- :meth:`XdfStream.skeletons`: a ``MoCap`` stream whose channels describe ``PositionX/Y/Z`` of the
  joints of a tracker hdtfusion knows (Azure Kinect or Xsens MVN names, units m, cm or mm) gives
  :class:`~hdtfusion.Skeleton` objects.
- :func:`convert` writes an MCAP recording that ``hdtfusion align`` and ``hdtfusion wellbeing``
  read: skeleton topics for the MoCap streams and ``SignalChunk`` topics for the other numeric
  streams (string streams are listed, not converted).

Importing this module does not import pyxdf; using it without the extra raises
:class:`~hdtfusion.MissingExtraError` naming ``hdtfusion[xdf]``.
"""

from __future__ import annotations

import contextlib
import heapq
import io
import logging
import math
import re
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.errors import InputError, require
from hdtfusion.progress import Progress

from .._files import file_path
from ..lsl.inlet import MocapLayout

__all__ = ["XdfRecording", "XdfStream", "check_chunks", "convert", "read_xdf"]

log = logging.getLogger(__name__)

#: The units of hdtfusion's LSL channel descriptions, back to the units of its recordings.
_UNITS_BACK = {"microvolts": "uV", "millivolts": "mV", "microsiemens": "uS", "seconds": "s", "milli-g": "mG"}


def _first(d: Any, key: str, default: Any = "") -> Any:
    """Pyxdf keeps every XML child as a list; the first one's value."""
    if not d or key not in d or not d[key]:
        return default
    return d[key][0]


def _flat(d: Any) -> dict[str, Any]:
    """Return a pyxdf XML node as a plain dict of first values (``None`` for an empty node)."""
    if not d:
        return {}
    return {k: (v[0] if isinstance(v[0], str) else _flat(v[0])) for k, v in d.items() if v}


@dataclass
class XdfStream:
    """One stream of an XDF file.

    Attributes
    ----------
    name, type, source_id, channel_format : str
    nominal_srate : float
        Hz; 0 for an irregular stream.
    channels : list of dict
        The channel descriptions (``label``, ``type``, ``unit``, ``marker``, ...), possibly empty.
    stamps : ndarray, shape (N,)
        Seconds: Unix time when :attr:`unix`, else the recorder's LSL clock.
    values : ndarray, shape (N, C), or list of lists of str for a string stream
    unix : bool
        Whether :attr:`stamps` are Unix seconds.
    hdtfusion : dict
        The ``<hdtfusion>`` part of the description (``frame_id``, ``joint_system``, ...), if any.
    """

    name: str
    type: str
    source_id: str
    channel_format: str
    nominal_srate: float
    channels: list[dict]
    stamps: np.ndarray
    values: Any
    unix: bool = False
    hdtfusion: dict = field(default_factory=dict)

    @property
    def is_skeleton(self) -> bool:
        """Tell whether the stream is a skeleton (``MoCap`` with position channels)."""
        return self.type.lower() == "mocap" and any(
            str(c.get("type", "")).startswith("Position") for c in self.channels
        )

    @property
    def is_numeric(self) -> bool:
        """Tell whether the stream's samples are numbers."""
        return self.channel_format != "string"

    def system(self) -> str:
        """Return the joint system of a MoCap stream: the one it names, or the one its markers fit.

        Returns
        -------
        str
            ``kinect`` or ``xsens``.
        """
        named = self.hdtfusion.get("joint_system")
        if named in ("kinect", "xsens"):
            return named
        for system in ("xsens", "kinect"):
            try:
                MocapLayout.from_channels(self.channels, system)
                return system
            except (InputError, KeyError, ValueError):
                continue
        raise InputError(f"XDF stream {self.name!r}: its markers are neither Azure Kinect nor Xsens MVN joints")

    def skeletons(self) -> list[hf.Skeleton]:
        """Return every sample of a MoCap stream as a skeleton.

        Every sample of a MoCap stream as a skeleton (metres; frame ``frame_id`` of the stream's
        hdtfusion description, else the stream's name made a valid tf2 frame id: letters, digits and
        ``_``, as :attr:`topic` makes its name).

        Returns
        -------
        list of Skeleton
            As above.
        """
        if not self.is_skeleton:
            raise InputError(f"XDF stream {self.name!r} ({self.type}) is not a MoCap stream with positions")
        values = np.asarray(self.values, dtype=np.float64)
        width = values.shape[1] if values.ndim == 2 else None
        try:
            layout = MocapLayout.from_channels(self.channels, self.system(), width)
        except InputError as exc:
            raise InputError(f"XDF stream {self.name!r}: {exc}") from None
        frame = str(self.hdtfusion.get("frame_id") or _plain_name(self.name, "frame"))
        return [layout.skeleton(v, float(t), frame) for t, v in zip(self.stamps, values)]

    @property
    def unit(self) -> str:
        """The unit of a numeric stream (its first channel's, in hdtfusion's spelling)."""
        unit = str(self.channels[0].get("unit", "")) if self.channels else ""
        return _UNITS_BACK.get(unit, unit)

    @property
    def topic(self) -> str:
        """The MCAP topic: the key of hdtfusion's own streams (``/polar_h10/ecg``), else ``/xdf/<name>``."""
        key = self.source_id.partition(":")[2]
        if key and "/" in key and self.hdtfusion:
            return "/" + key
        return "/xdf/" + _plain_name(self.name, "stream")


def _plain_name(name: str, default: str) -> str:
    """Return ``name`` as a valid frame id.

    ``name`` with every run of characters other than letters, digits and ``_`` made one ``_``
    (``"Xsens MVN"`` -> ``"Xsens_MVN"``): a valid ROS topic part and tf2 frame id.
    """
    return re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_") or default


@dataclass
class XdfRecording:
    """The streams of an XDF file and what :func:`read_xdf` did with their clocks."""

    path: str
    streams: list[XdfStream]
    unix_offset_s: float | None  # recorder's LSL clock -> Unix, when a stream told it

    def __repr__(self) -> str:
        """Describe the recording and its streams."""
        kinds = ", ".join(f"{s.name} ({s.type}, {len(s.stamps)})" for s in self.streams)
        return f"XdfRecording({self.path}: {kinds})"


def _stream_of(s: dict, synchronize_clocks: bool) -> tuple[XdfStream, float | None]:
    """One stream pyxdf read, and the Unix offset its hdtfusion description gives (or None).

    A header value of the wrong kind raises what Python raises, turned into an InputError by the caller.
    """
    info = s["info"]
    desc = (info.get("desc") or [None])[0] or {}
    chans = []
    ch_node = _first(desc, "channels", None)
    if ch_node:
        chans = [_flat(c) for c in ch_node.get("channel", [])]
    own = _flat(_first(desc, "hdtfusion", None) or {})
    stamps = np.asarray(s["time_stamps"], dtype=np.float64)
    fmt = _first(info, "channel_format")
    values = s["time_series"] if fmt == "string" else np.asarray(s["time_series"], dtype=np.float64)
    stream = XdfStream(
        name=_first(info, "name"),
        type=_first(info, "type"),
        source_id=_first(info, "source_id"),
        channel_format=fmt,
        nominal_srate=float(_first(info, "nominal_srate", "0") or 0),
        channels=chans,
        stamps=stamps,
        values=values,
        hdtfusion=own,
    )
    if not (math.isfinite(stream.nominal_srate) and stream.nominal_srate >= 0):
        raise ValueError(f"nominal_srate {stream.nominal_srate!r} is not a rate in Hz")
    own_offset = None
    if "unix_minus_lsl_clock_s" in own:
        # the sender's LSL clock -> Unix, minus the sender -> recorder offset pyxdf applied
        clock = np.asarray(s.get("clock_values") or [0.0], dtype=np.float64)
        own_offset = float(own["unix_minus_lsl_clock_s"]) - (float(np.median(clock)) if synchronize_clocks else 0.0)
        if not math.isfinite(own_offset):
            raise ValueError(f"unix_minus_lsl_clock_s gives the offset {own_offset!r}")
    return stream, own_offset


_ITEM_BYTES = {"float32": 4, "double64": 8, "int8": 1, "int16": 2, "int32": 4, "int64": 8, "string": 2}


def check_chunks(path: Any) -> None:
    """Check an XDF file's chunks against its bytes before it is parsed.

    Walk an XDF file's chunks and refuse, with an :class:`~hdtfusion.InputError` naming the chunk's
    offset, one whose length runs past the end of the file, a stream header whose channel count or
    format cannot be, and a Samples chunk that declares more samples than its bytes can hold (each
    sample takes at least one byte for its time stamp and ``channel_count`` values of its format; a
    string at least two). So a count or a length a corrupted file gives never becomes an allocation.

    Parameters
    ----------
    path : str or os.PathLike
        The XDF file.
    """
    import re

    p = file_path(path, "XDF file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read the XDF file {p}: {exc}") from None
    n, o = len(data), 4
    streams: dict[int, tuple[int, int]] = {}  # stream id -> (channels, least bytes per value)

    def varlen(at: int) -> tuple[int, int]:
        if at >= n or data[at] not in (1, 4, 8):
            raise InputError(f"{path}: a length at byte {at} has no valid size byte")
        size = data[at]
        if at + 1 + size > n:
            raise InputError(f"{path}: a length at byte {at} runs past the end of the file")
        return int.from_bytes(data[at + 1 : at + 1 + size], "little"), at + 1 + size

    while o < n:
        length, body = varlen(o)
        if length < 2 or body + length > n:
            raise InputError(f"{path}: the chunk at byte {o} says {length:,} bytes, the file has {n - body:,} left")
        tag = int.from_bytes(data[body : body + 2], "little")
        content = data[body + 2 : body + length]
        if tag in (2, 3) and len(content) < 4:
            raise InputError(f"{path}: the chunk at byte {o} is too short for its stream id")
        if tag == 2:
            text = content[4:].decode("utf-8", "replace")
            declared = re.search(r"<channel_count>\s*(\d+)\s*</channel_count>", text)
            fmt = re.search(r"<channel_format>\s*(\w+)\s*</channel_format>", text)
            channels = int(declared.group(1)) if declared else 0
            item = _ITEM_BYTES.get(fmt.group(1) if fmt else "", 0)
            if not 0 < channels <= n or not item:
                raise InputError(f"{path}: the stream header at byte {o} gives {channels:,} channels of format "
                                 f"{fmt.group(1) if fmt else '?'!r}")  # fmt: skip
            streams[int.from_bytes(content[:4], "little")] = (channels, item)
        elif tag == 3:
            sid = int.from_bytes(content[:4], "little")
            count, first = varlen(body + 2 + 4)
            channels, item = streams.get(sid, (1, 1))
            least = count * (1 + channels * item)
            if least > body + length - first:
                raise InputError(
                    f"{path}: the Samples chunk at byte {o} of stream {sid} declares {count:,} samples, "
                    f"which need at least {least:,} bytes; it has {body + length - first:,}"
                )
        o = body + length


def _safe_name(s: Any, k: int) -> str:
    """Return the stream's name for a message, whatever its header holds."""
    try:
        return repr(str(_first(s["info"], "name")))
    except Exception:  # the header is what is broken
        return f"#{k + 1}"


class _Damage(logging.Handler):
    """What pyxdf logs of the damage it skips over while it reads (its messages, in order)."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.said: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        """Keep the message of a record about damage; pass over pyxdf's other notes."""
        text = record.getMessage()
        if record.levelno >= logging.ERROR or "corrupt" in text or "boundary chunk" in text:
            self.said.append(text.split("\n", 1)[0])


def read_xdf(path: Any, *, synchronize_clocks: bool = True, dejitter_timestamps: bool = True) -> XdfRecording:
    """Read every stream of an XDF file (see the module docstring for the clocks).

    Parameters
    ----------
    path : str or os.PathLike
        The XDF file.
    synchronize_clocks : bool
        Map each stream to the recorder's clock (pyxdf's clock offsets).
    dejitter_timestamps : bool
        Smooth the stamps of regular streams (pyxdf's dejittering).

    Returns
    -------
    XdfRecording
        The streams.

    Raises
    ------
    MissingExtraError
        Without pyxdf (``pip install hdtfusion[xdf]``).
    InputError
        A file that is missing or is not XDF.
    """
    pyxdf = require("pyxdf", "xdf", "reading XDF files")
    p = file_path(path, "XDF file")
    if not p.is_file():
        raise InputError(f"No such XDF file: {p}")
    with open(p, "rb") as f:
        magic = f.read(4)
    if magic != b"XDF:":
        raise InputError(f"{p} is not an XDF file (it starts with {magic.hex(' ')}, not 'XDF:')")
    check_chunks(p)  # what pyxdf would allocate, against the bytes there are, before it does
    quiet, damage = logging.getLogger("pyxdf"), _Damage()
    level, propagate = quiet.level, quiet.propagate
    quiet.setLevel(logging.WARNING)  # its notes on streams without clock offsets are not the user's concern
    quiet.addHandler(damage)
    quiet.propagate = False  # its tracebacks of a damaged chunk become one warning below
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            raw, _ = pyxdf.load_xdf(
                str(p), synchronize_clocks=synchronize_clocks, dejitter_timestamps=dejitter_timestamps, verbose=False
            )
    except Exception as exc:  # pyxdf raises what its parser meets
        raise InputError(f"{p}: cannot read the XDF file ({type(exc).__name__}: {exc})") from exc
    finally:
        quiet.removeHandler(damage)
        quiet.setLevel(level)
        quiet.propagate = propagate
    if damage.said:
        warnings.warn(
            f"{p}: the file is damaged: pyxdf skipped forward {len(damage.said)} time(s) to the next boundary "
            f"chunk ({damage.said[0]}); what lay between is lost",
            RuntimeWarning,
            stacklevel=2,
        )
    streams, unix_offset = [], None
    for k, s in enumerate(raw):
        try:
            stream, own_offset = _stream_of(s, synchronize_clocks)
        except (AttributeError, TypeError, ValueError, KeyError, IndexError, OverflowError) as exc:
            name = _safe_name(s, k)
            raise InputError(
                f"{p}: XDF stream {name}: a header value is not of its kind ({type(exc).__name__}: {exc})"
            ) from None
        if unix_offset is None and own_offset is not None:
            unix_offset = own_offset
        streams.append(stream)
    if unix_offset is not None:
        for stream in streams:
            stream.stamps = stream.stamps + unix_offset
            stream.unix = True
    return XdfRecording(str(p), streams, unix_offset)


def convert(source: Any, out: Any, *, chunk_s: float = 1.0, progress: bool = True) -> dict[str, int]:
    """Write the streams of an XDF file (a path, or what :func:`read_xdf` gave for it) as an MCAP recording.

    Returns messages per topic.

    MoCap streams become ``StampedSkeleton`` topics, other numeric streams ``SignalChunk`` topics in
    chunks of ``chunk_s`` seconds (one message per sample for an irregular stream), all written in
    stamp order as a live recording has them; string streams are not converted (a log line says
    so). Requires the extras ``xdf`` and ``mcap``.

    Parameters
    ----------
    source : str, os.PathLike or XdfRecording
        The XDF file.
    out : str or os.PathLike
        The MCAP file.
    chunk_s : float
        Seconds of samples per SignalChunk message.
    progress : bool
        Show a progress line.

    Returns
    -------
    dict of str to int
        As above.
    """
    from ..mcap_io import Recorder

    rec_in = source if isinstance(source, XdfRecording) else read_xdf(source)
    for s in rec_in.streams:  # checked before the output is opened
        _check_stamps(s, rec_in.path)
    counts: dict[str, int] = {}
    feeds = []
    for s in rec_in.streams:
        if not len(s.stamps):
            continue
        if s.is_skeleton:
            feeds.append(_skeleton_items(s))
            counts[s.topic] = len(s.stamps)
        elif s.is_numeric:
            feeds.append(_signal_chunks(s, chunk_s))
            counts[s.topic] = math.ceil(len(s.stamps) / _chunk_len(s, chunk_s))
        else:
            log.info("XDF stream %r (%s strings) not converted", s.name, s.type)
    with Recorder(out) as rec, Progress(sum(counts.values()), f"writing {out}", enabled=progress) as bar:
        for k, (_, topic, payload) in enumerate(heapq.merge(*feeds, key=lambda e: e[0])):
            if isinstance(payload, hf.Skeleton):
                rec.write_skeleton(topic, payload)
            else:
                rec.write_signal(topic, **payload)
            if k % 1000 == 999:
                bar.update(1000)
    return counts


#: The largest stamp taken for seconds (the year 5138), as for every stream hdtfusion reads.
_MAX_STAMP_S = 1e11


def _check_stamps(s: XdfStream, path: str) -> None:
    """Refuse a stream whose time stamps are not finite seconds (NaN, inf, 1e300)."""
    bad = ~np.isfinite(s.stamps) | (np.abs(s.stamps) > _MAX_STAMP_S)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{path}: XDF stream {s.name!r}: {int(bad.sum()):,} time stamps are not finite seconds "
            f"(the first, #{k + 1}, is {s.stamps[k]!r})"
        )


def _skeleton_items(s: XdfStream):
    topic = s.topic
    for skel in s.skeletons():
        yield skel.stamp, topic, skel


def _signal_chunks(s: XdfStream, chunk_s: float):
    n = _chunk_len(s, chunk_s)
    values = np.asarray(s.values, dtype=np.float64)
    values = values[:, 0] if values.ndim == 2 and values.shape[1] == 1 else values
    for k in range(0, len(s.stamps), n):
        st = s.stamps[k : k + n]
        fields = {
            "sensor": s.name,
            "unit": s.unit,
            "sample_rate": s.nominal_srate,
            "stamps": st,
            "values": values[k : k + n],
        }
        yield float(st[-1]), s.topic, fields


def _chunk_len(s: XdfStream, chunk_s: float) -> int:
    return max(1, round(chunk_s * s.nominal_srate)) if s.nominal_srate > 0 else 1
