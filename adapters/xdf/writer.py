"""A minimal XDF 1.0 writer, from the format's specification (no dependency: it needs no ``xdf`` extra).

It writes what LabRecorder writes, so that ``hdtfusion demo --xdf`` can give ``hdtfusion convert`` a
file to read, and the tests can build the files they need.

File: the magic ``XDF:``, then chunks ``[NumLengthBytes][Length][Tag u16][content]``, the length
counting the tag and the content. Tags: 1 FileHeader (XML), 2 StreamHeader (u32 stream id + XML),
3 Samples (u32 id + varlen count + samples: ``[TimeStampBytes 0|8][f64 stamp][values]``),
4 ClockOffset (u32 id + f64 collection time + f64 offset), 6 StreamFooter (u32 id + XML).
A variable-length integer is ``[NumLengthBytes 1|4|8][that many bytes LE]``; strings are a
varlen byte count followed by the UTF-8 bytes.
"""

from __future__ import annotations

import struct
from typing import Any
from xml.sax.saxutils import escape

import numpy as np

_FORMATS = {"float32": "<f4", "double64": "<f8", "int8": "<i1", "int16": "<i2", "int32": "<i4", "int64": "<i8"}


def _varlen(n: int) -> bytes:
    if n < 256:
        return struct.pack("<BB", 1, n)
    if n < 2**32:
        return struct.pack("<BI", 4, n)
    return struct.pack("<BQ", 8, n)


def _chunk(tag: int, content: bytes) -> bytes:
    return _varlen(len(content) + 2) + struct.pack("<H", tag) + content


def _xml(tag: str, fields: dict) -> str:
    def body(d: dict) -> str:
        out = []
        for k, v in d.items():
            if isinstance(v, list):  # repeated children
                out += [f"<{k}>{body(x)}</{k}>" for x in v]
            elif isinstance(v, dict):
                out.append(f"<{k}>{body(v)}</{k}>")
            else:
                out.append(f"<{k}>{escape(str(v))}</{k}>")
        return "".join(out)

    return f'<?xml version="1.0"?><{tag}>{body(fields)}</{tag}>'


__all__ = ["XdfWriter"]


class XdfWriter:
    """Build an XDF file in memory.

    ``add_stream`` (or ``add_stream_header``, ``add_stream_xml``), ``samples``, ``clock_offset``,
    ``footer``, ``save``.
    """

    def __init__(self) -> None:
        self.parts = [b"XDF:", _chunk(1, _xml("info", {"version": "1.0"}).encode())]
        self.formats: dict[int, str] = {}

    def add_stream(
        self, sid: int, name: str, type_: str, channel_count: int, srate: float, fmt: str, desc: Any = None
    ) -> None:
        """Write a stream header from its fields.

        Parameters
        ----------
        sid : int
            The stream's id.
        name, type_ : str
            Its name and content type.
        channel_count : int
            Its channels.
        srate : float
            Its nominal rate, Hz (0: irregular).
        fmt : str
            Its channel format.
        desc : Any, optional
            Its description.
        """
        info = {
            "name": name,
            "type": type_,
            "channel_count": channel_count,
            "nominal_srate": srate,
            "channel_format": fmt,
            "source_id": f"{name}-src",
            "created_at": 100.0,
            "desc": desc or {},
        }
        self.formats[sid] = fmt
        self.parts.append(_chunk(2, struct.pack("<I", sid) + _xml("info", info).encode()))

    def add_stream_header(self, sid: int, header: dict) -> None:
        """Write a stream header made by :func:`hdtfusion.adapters.lsl.stream_header`.

        A stream header from :func:`hdtfusion.adapters.lsl.stream_header` (as an outlet describes
        itself, plus the recorder's ``created_at``).

        Parameters
        ----------
        sid : int
            The stream's id.
        header : dict
            The header.
        """
        self.formats[sid] = header["channel_format"]
        info = {k: v for k, v in header.items() if k != "desc"} | {"created_at": 0.0, "desc": header["desc"]}
        self.parts.append(_chunk(2, struct.pack("<I", sid) + _xml("info", info).encode()))

    def add_stream_xml(self, sid: int, xml: str, fmt: str) -> None:
        """Write a stream header as given.

        A stream header as given (the XML a liblsl outlet describes itself with).

        Parameters
        ----------
        sid : int
            The stream's id.
        xml : str
            The header's XML.
        fmt : str
            Its channel format.
        """
        self.formats[sid] = fmt
        self.parts.append(_chunk(2, struct.pack("<I", sid) + xml.encode()))

    def samples(self, sid: int, stamps: Any, values: Any) -> None:
        """Write a Samples chunk of a stream.

        Parameters
        ----------
        sid : int
            The stream's id.
        stamps : array_like, shape (n,)
            The samples' stamps, the stream's clock.
        values : array_like, shape (n, channels)
            The samples.
        """
        fmt = self.formats[sid]
        out = [struct.pack("<I", sid), _varlen(len(stamps))]
        for t, row in zip(stamps, values):
            out.append(b"\x08" + struct.pack("<d", float(t)) if t is not None else b"\x00")
            if fmt == "string":
                for s in row:
                    b = s.encode()
                    out.append(_varlen(len(b)) + b)
            else:
                out.append(np.asarray(row, dtype=_FORMATS[fmt]).tobytes())
        self.parts.append(_chunk(3, b"".join(out)))

    def clock_offset(self, sid: int, collection_time: float, offset: float) -> None:
        """Write a ClockOffset chunk of a stream.

        Parameters
        ----------
        sid : int
            The stream's id.
        collection_time : float
            When the offset was measured, the stream's clock.
        offset : float
            The recorder's clock minus the stream's, seconds.
        """
        self.parts.append(_chunk(4, struct.pack("<Idd", sid, collection_time, offset)))

    def footer(self, sid: int, first: float, last: float, count: int) -> None:
        """Write a StreamFooter chunk of a stream.

        Parameters
        ----------
        sid : int
            The stream's id.
        first, last : float
            Its first and last stamps.
        count : int
            Its samples.
        """
        info = {"first_timestamp": first, "last_timestamp": last, "sample_count": count}
        self.parts.append(_chunk(6, struct.pack("<I", sid) + _xml("info", info).encode()))

    def save(self, path: Any) -> None:
        """Write the file.

        Parameters
        ----------
        path : str or os.PathLike
            The file.
        """
        with open(path, "wb") as f:
            f.write(b"".join(self.parts))
