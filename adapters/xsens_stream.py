"""The Xsens MVN real-time network stream (UDP).

Datagram parsing, fragment reassembly, and a receiver that yields :class:`hdtfusion.Skeleton` per
pose sample.

Everything is big-endian. A datagram is a 24-byte header (``MXTP`` + two ASCII digits of the type,
sample counter, datagram counter with bit 7 = last fragment, item count, time code in ms, character
id, body/prop/finger counts, payload size) and items. Type ``02`` (quaternion pose) items are
``int32 id, 3 float32 position (m), 4 float32 quaternion (w, x, y, z)``, Z-up by default. Fragments
are reassembled by (type, character, sample counter); incomplete frames time out; anything that does
not start with ``MXTP`` (JSON control text, garbage) is counted and dropped.
"""

from __future__ import annotations

import asyncio
import logging
import struct
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.errors import ProtocolError

from ._files import refuse_foreign

log = logging.getLogger(__name__)

__all__ = ["Datagram", "MvnReceiver", "Reassembler", "parse_datagram", "pose_items", "udp_source"]

DEFAULT_PORT = 9763
_HEADER = struct.Struct(">6sIBBIBBBB2xH")
ITEM_SIZES = {"01": 28, "02": 32, "03": 16, "05": 32, "20": 20, "21": 40, "22": 44, "24": 12}


@dataclass(frozen=True)
class Datagram:
    """One UDP datagram of the MVN network stream, its header parsed."""

    message_type: str
    sample_counter: int
    fragment: int
    last: bool
    items: int
    time_code_ms: int
    character: int
    body_count: int
    prop_count: int
    finger_count: int
    payload: bytes


@refuse_foreign("MVN datagram")
def parse_datagram(data: bytes) -> Datagram:
    """Parse one UDP datagram of the MVN network stream.

    Parse one UDP datagram; :class:`~hdtfusion.ProtocolError` (with the bytes in hex) if it is not
    an MVN datagram.

    Parameters
    ----------
    data : bytes
        The datagram.

    Returns
    -------
    Datagram
        Its header and payload.
    """
    data = bytes(data)
    if len(data) < 24 or not data.startswith(b"MXTP"):
        raise ProtocolError("not an MVN datagram (expected MXTP and a 24-byte header)", data)
    ident, sample, dcount, items, tc, char, nbody, nprop, nfinger, size = _HEADER.unpack_from(data)
    mtype = ident[4:6].decode("ascii", "replace")
    payload = data[24:]
    if size and size != len(payload):
        raise ProtocolError(f"MVN datagram announces {size} payload bytes but has {len(payload)}", data)
    per = ITEM_SIZES.get(mtype)
    if per is not None and len(payload) != items * per:
        raise ProtocolError(
            f"MVN type {mtype} datagram: {items} items of {per} bytes do not make {len(payload)} bytes", data
        )
    return Datagram(mtype, sample, dcount & 0x7F, bool(dcount & 0x80), items, tc, char, nbody, nprop, nfinger, payload)


@refuse_foreign("MVN datagram")
def pose_items(payload: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Type-02 items -> ``(ids (n,), positions (n, 3) m, quaternions (n, 4) as (w, x, y, z))``.

    Parameters
    ----------
    payload : bytes
        A type-02 message's payload.

    Returns
    -------
    ids : ndarray of int, shape (n,)
        Segment ids.
    positions : ndarray, shape (n, 3)
        Metres.
    quaternions : ndarray, shape (n, 4)
        ``(w, x, y, z)``.
    """
    arr = np.frombuffer(payload, dtype=np.dtype([("id", ">i4"), ("p", ">f4", 3), ("q", ">f4", 4)]))
    with np.errstate(invalid="ignore"):  # a signalling NaN on the wire becomes a NaN, said by no warning
        return arr["id"].astype(np.int64), arr["p"].astype(np.float64), arr["q"].astype(np.float64)


@dataclass
class _Partial:
    first_seen: float
    parts: dict = field(default_factory=dict)
    last_index: int | None = None
    header: Datagram | None = None


#: A sample counter that jumps further than this (10 s at 240 Hz) starts a new mapping instead of
#: counting the samples in between as lost (one bogus counter cannot add millions to ``lost``).
MAX_COUNTER_JUMP = 2400
#: Frames the reassembler waits for at once; older ones are dropped (counted) beyond it.
MAX_PARTIAL = 64


class Reassembler:
    """Collect fragments into frames.

    ``feed(datagram, now)`` returns the frames it completes as ``(first_datagram, payload)``. Frames
    incomplete after ``timeout`` seconds are dropped (counted).
    """

    def __init__(self, timeout: float = 0.5) -> None:
        self.timeout = timeout
        self._partial: dict[tuple, _Partial] = {}
        self.incomplete = 0

    def feed(self, d: Datagram, now: float) -> list[tuple[Datagram, bytes]]:
        """Take a datagram; return the whole messages it completes, with their payloads.

        Parameters
        ----------
        d : Datagram
            A datagram.
        now : float
            Monotonic seconds (old partial messages expire).

        Returns
        -------
        list of (Datagram, bytes)
            As above.
        """
        out = []
        if d.fragment == 0 and d.last:
            out.append((d, d.payload))
        else:
            key = (d.message_type, d.character, d.sample_counter)
            p = self._partial.setdefault(key, _Partial(now))
            p.parts[d.fragment] = d
            if d.last:
                p.last_index = d.fragment
            if d.fragment == 0:
                p.header = d
            if p.last_index is not None and all(i in p.parts for i in range(p.last_index + 1)):
                del self._partial[key]
                ordered = [p.parts[i] for i in range(p.last_index + 1)]
                out.append((ordered[0], b"".join(x.payload for x in ordered)))
            elif len(self._partial) > MAX_PARTIAL:  # a flood of fragments that never complete
                oldest = min(self._partial, key=lambda k: self._partial[k].first_seen)
                del self._partial[oldest]
                self.incomplete += 1
        for key in [k for k, p in self._partial.items() if now - p.first_seen > self.timeout]:
            del self._partial[key]
            self.incomplete += 1
        return out


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, receiver: MvnReceiver) -> None:
        self.r = receiver

    def datagram_received(self, data, addr) -> None:
        self.r._on_datagram(data, time.time())


class MvnReceiver:
    """Receive MVN pose datagrams (type 02) on UDP and yield one Skeleton per complete sample.

    Parameters
    ----------
    host : str
        Where to listen (default 127.0.0.1; bind elsewhere explicitly).
    port : int
        The UDP port (default 9763).
    character : int
        The character id to keep (0 with one suit).
    frame_id : str
        Frame of the skeletons (MVN streams Z-up by default).
    fragment_timeout : float
        Seconds after which an incomplete fragmented datagram is dropped.

    Notes
    -----
    Host time: ``t = t0 + time_code / 1000`` with ``t0 = min(receive time - time_code / 1000)``
    over the samples received (refined while streaming); a falling sample counter (a new recording)
    starts a new mapping, as does a jump of more than :data:`MAX_COUNTER_JUMP`. ``counts`` holds
    received, garbage, lost (counter gaps), restarts and incomplete.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        *,
        character: int = 0,
        frame_id: str = "xsens",
        fragment_timeout: float = 0.5,
    ) -> None:
        self.host, self.port, self.character, self.frame_id = host, port, character, frame_id
        self._asm = Reassembler(fragment_timeout)
        self._queue: asyncio.Queue = asyncio.Queue()
        self._transport: Any = None
        self._last_sample: int | None = None
        self._t0: float | None = None
        self.counts = {"datagrams": 0, "garbage": 0, "samples": 0, "lost": 0, "restarts": 0, "other_types": 0}

    async def __aenter__(self) -> MvnReceiver:
        """Bind the UDP socket."""
        loop = asyncio.get_running_loop()
        self._transport, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(self), local_addr=(self.host, self.port)
        )
        self.port = self._transport.get_extra_info("sockname")[1]
        return self

    async def __aexit__(self, *exc) -> None:
        """Close the socket."""
        if self._transport is not None:
            self._transport.close()
        self._queue.put_nowait(None)

    def _on_datagram(self, data: bytes, now: float) -> None:
        self.counts["datagrams"] += 1
        try:
            d = parse_datagram(data)
        except ProtocolError as exc:
            self.counts["garbage"] += 1
            log.debug("dropped a datagram: %s", exc)
            return
        if d.message_type != "02":
            self.counts["other_types"] += 1
            return
        if d.character != self.character:
            return
        for head, payload in self._asm.feed(d, now):
            try:
                ids, pos, _q = pose_items(payload)
            except ValueError as exc:
                self.counts["garbage"] += 1
                log.warning("dropped a malformed pose frame: %s", exc)
                continue
            n = head.body_count or int(np.sum((ids >= 1) & (ids <= 23)))
            body = (ids >= 1) & (ids <= 23)
            keep = np.flatnonzero(body)[:n]
            try:
                skel_ids, skel_pos = ids[keep], pos[keep]
                if len(set(skel_ids.tolist())) != skel_ids.size:
                    raise ProtocolError(f"a pose frame repeats segment ids {skel_ids.tolist()}", payload[:64])
            except ProtocolError as exc:
                self.counts["garbage"] += 1
                log.debug("dropped a malformed pose frame: %s", exc)
                continue
            if self._last_sample is not None:
                jump = head.sample_counter - self._last_sample
                if jump < 0 or jump > MAX_COUNTER_JUMP:
                    self._t0 = None  # a new recording, or a counter that cannot be this one's
                    self.counts["restarts"] += 1
                elif jump > 1:
                    self.counts["lost"] += jump - 1
            self._last_sample = head.sample_counter
            rel = head.time_code_ms / 1000.0
            bound = now - rel
            self._t0 = bound if self._t0 is None else min(self._t0, bound)
            self.counts["samples"] += 1
            skel = hf.Skeleton(skel_ids, skel_pos, self._t0 + rel, self.frame_id, system="xsens", check=False)
            self._queue.put_nowait(skel)

    async def skeletons(self):
        """Skeletons as they complete, until the receiver is closed."""
        while True:
            s = await self._queue.get()
            if s is None:
                return
            yield s


async def udp_source(options: dict):
    """Yield the MVN stream as a live-session source (``host``, ``port``, ``character``); the moving stream.

    Parameters
    ----------
    options : dict
        The source's options and its ``name``.
    """
    from hdtfusion.streams import ClockWatch, Item

    watch = ClockWatch("MVN time code (s)")  # host = time code / 1000 + t0
    async with MvnReceiver(
        options.get("host", "127.0.0.1"),
        int(options.get("port", DEFAULT_PORT)),
        character=int(options.get("character", 0)),
    ) as rx:
        async for s in rx.skeletons():
            if rx._t0 is not None:
                clock = watch.update(rx._t0, s.stamp)
                if clock is not None:
                    yield clock
            yield Item("inertial", "skeleton", s.stamp, s, "moving")


def _check_udp(options: dict, key: str) -> dict:
    from hdtfusion import streams as S

    spec = {"host": S.string, "port": S.port, "character": S.number(low=0, integer=True)}
    return S.check_options(options, spec, key)


udp_source.check_options = _check_udp  # type: ignore[attr-defined]
