"""A signal topic's ``SignalChunk`` messages decoded in batches: :class:`SignalBuilder`.

:func:`~hdtfusion.adapters.mcap_io.read_signals` decodes each message through the schema's CDR
codec: about twenty field decoders a message, 15-20 µs, which an hour of EDA at 1000 Hz in chunks
of 100 samples (38,400 messages) pays for every analysis. Consecutive messages of the same byte
length are decoded together here: the first message's field offsets are found once, the batch's
bytes stacked into one array, its structure (the string lengths, the sample and channel counts,
the sensor and unit) checked to be the first message's in every row, and each field read with one
numpy index over the batch. The result is what :func:`~hdtfusion.adapters.mcap_io.reader.signal_from`
gives each message (tests/test_mcap_io.py holds them equal over random layouts). A run of fewer
than :data:`SHORT` messages, a batch whose rows differ in structure, a schema other than
hdtfusion's, big-endian CDR, or samples that fail the checks go through ``signal_from`` one message
at a time, so their errors and warnings are the same.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from hdtfusion.errors import InputError, ProtocolError

from . import messages as M
from .reader import Skips, defines_as_ours, signal_from

__all__ = ["SignalBuilder", "standard_signal_layout"]

#: Messages decoded together at most (bounds the memory of a batch).
BATCH = 4096
#: Runs of fewer messages of one length are decoded one by one.
SHORT = 8
_TYPE = "hdtfusion_msgs/SignalChunk"
_U32 = struct.Struct("<I")


def standard_signal_layout(codec: Any) -> bool:
    """Tell whether a schema's ``SignalChunk`` (and its header) is the one hdtfusion writes.

    Parameters
    ----------
    codec : Codec
        The codec of a ``SignalChunk`` topic's schema.

    Returns
    -------
    bool
        Whether the batched decoder may read its messages.
    """
    cached = getattr(codec, "_hdt_standard_signal", None)
    if cached is None:
        types = (_TYPE, "std_msgs/Header", "builtin_interfaces/Time")
        cached = codec._hdt_standard_signal = defines_as_ours(codec, M.ROS_NAMES["SignalChunk"], types)
    return cached


class SignalBuilder:
    """Collects one signal topic's messages, in file order, as the chunks ``signal_from`` gives.

    Parameters
    ----------
    topic : str
        The topic (named by the warnings of skipped messages).
    """

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self._chunks: list[dict] = []
        self._batch: list[bytes] = []
        self._times: list[int] = []
        self._codec: Any = None  # the batch's
        self._skips = Skips(topic)

    def add(self, t: str, codec: Any, data: bytes, log_time: int) -> None:
        """Add one message (batched when it has hdtfusion's layout).

        Parameters
        ----------
        t : str
            The message's normalised type.
        codec : Codec
            Its schema's codec.
        data : bytes
            The message.
        log_time : int
            Its log time, ns (named by a warning).
        """
        if t == _TYPE and standard_signal_layout(codec) and len(data) >= 4 and data[:2] == b"\x00\x01":
            batch = self._batch
            if batch and (len(data) != len(batch[0]) or codec is not self._codec or len(batch) >= BATCH):
                self._flush()
            self._codec = codec
            self._batch.append(bytes(data))
            self._times.append(log_time)
            return
        self._flush()
        self._one(t, codec, data, log_time)

    def close(self) -> list[dict]:
        """Return the chunks of every message added (in order), warning once of those left out.

        Returns
        -------
        list of dict
            One per message read, as ``signal_from`` gives it.
        """
        self._flush()
        self._skips.close()
        return self._chunks

    @property
    def skipped(self) -> int:
        """Messages left out because their bytes did not match their schema."""
        return self._skips.count

    def _one(self, t: str, codec: Any, data: bytes, log_time: int) -> None:
        try:
            self._chunks.append(signal_from(t, codec, data))
        except (ProtocolError, InputError) as exc:
            self._skips.add(log_time, exc)

    def _flush(self) -> None:
        if not self._batch:
            return
        # a short run (the strap's RR notifications alternate one and two intervals) costs less
        # one by one than the batch's set-up
        got = _decode_batch(self._batch) if len(self._batch) >= SHORT else None
        if got is None:  # a short run, another structure in the batch, or samples that fail the checks
            for data, lt in zip(self._batch, self._times):
                self._one(_TYPE, self._codec, data, lt)
        else:
            self._chunks.extend(got)
        self._batch.clear()
        self._times.clear()


def _layout(body: bytes) -> dict | None:
    """Return the field offsets of one message's body (after the 4-byte header), None if not plain.

    Little-endian CDR of hdtfusion's ``SignalChunk``: the header's time and frame id, the sensor
    and unit, the rate, the channel count, the three sequences and the gap count, with nothing after.
    """
    out: dict[str, Any] = {"words": []}  # words: the offsets of every length and count (uint32)
    o = 8  # the header's stamp (int32, uint32)
    try:
        for name in ("frame_id", "sensor", "unit"):
            n = _U32.unpack_from(body, o)[0]
            out["words"].append(o)
            out[name] = (o + 4, o + 4 + n)
            o = -(-(o + 4 + n) // 4) * 4
        o = -(-o // 8) * 8
        out["rate"] = o
        out["channels"] = o + 8
        out["words"].append(o + 8)
        o += 12
        for name, size in (("stamps", 8), ("values", 8), ("sensor_stamps_ns", 8)):
            o = -(-o // 4) * 4
            n = _U32.unpack_from(body, o)[0]
            out["words"].append(o)
            o += 4
            if n:
                o = -(-o // size) * size
            out[name] = (o, n)
            o += n * size
        o = -(-o // 4) * 4
        _U32.unpack_from(body, o)
        out["gaps"] = o
    except struct.error:
        return None
    return out if o + 4 == len(body) else None  # the offsets grow, so every field lies inside


def _decode_batch(datas: list[bytes]) -> list[dict] | None:
    """Decode messages of one byte length together; None when their structure differs."""
    body0 = datas[0][4:]
    at = _layout(body0)
    if at is None:
        return None
    ch = _U32.unpack_from(body0, at["channels"])[0]
    (s_at, n_st), (v_at, n_v), (x_at, n_x) = at["stamps"], at["values"], at["sensor_stamps_ns"]
    if ch < 1 or n_v % ch or (ch > 1 and n_v // ch != n_st):
        return None  # signal_from refuses it: each message says so itself
    L = len(datas[0])
    B = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), L)[:, 4:]
    fixed = [(w, w + 4) for w in at["words"]] + [at["sensor"], at["unit"]]
    if any((B[:, a:b] != B[:1, a:b]).any() for a, b in fixed):
        return None  # another layout or another sensor within the batch: one by one

    def block(a: int, n: int, dtype: str) -> np.ndarray:
        return np.ascontiguousarray(B[:, a : a + 8 * n]).view(dtype).astype(dtype[1:], copy=False)

    try:
        sensor, unit = (bytes(body0[a:b]).rstrip(b"\0").decode("utf-8") for a, b in (at["sensor"], at["unit"]))
    except UnicodeDecodeError:
        return None
    rates = block(at["rate"], 1, "<f8")[:, 0]
    stamps, values, sensor_ns = block(s_at, n_st, "<f8"), block(v_at, n_v, "<f8"), block(x_at, n_x, "<i8")
    if ch > 1:
        values = values.reshape(len(datas), n_v // ch, ch)
    gaps = np.ascontiguousarray(B[:, at["gaps"] : at["gaps"] + 4]).view("<u4")[:, 0]
    rows = zip(list(stamps), list(values), list(sensor_ns), rates.tolist(), gaps.tolist())
    return [
        {"sensor": sensor, "unit": unit, "sample_rate": r, "stamps": st, "values": v, "sensor_stamps_ns": x, "gaps": g}
        for st, v, x, r, g in rows
    ]
