"""Skeletons from an LSL stream: any body tracker that publishes its joints to LSL as a ``MoCap`` stream."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

import hdtfusion as hf
from hdtfusion.errors import ConfigError, InputError
from hdtfusion.joints import JOINT_SETS, joint_id
from hdtfusion.streams import ClockWatch, Item

from ._common import clock_offset, configure

log = logging.getLogger(__name__)

__all__ = ["MocapLayout", "channels_of", "skeleton_source"]

_SCALE = {
    "": 1.0,
    "m": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "metres": 1.0,
    "mm": 1e-3,
    "millimeters": 1e-3,
    "millimetres": 1e-3,
    "cm": 1e-2,
    "centimeters": 1e-2,
    "centimetres": 1e-2,
}


# the system's own joint names first (an MVN segment name such as "RightShoulder" is also a BVH joint
# name for another segment; the stream's names are the ones our outlets write)
_OWN_NAMES = {system: {n.lower(): i for i, n in names.items()} for system, names in JOINT_SETS.items()}


def _marker_id(system: str, marker: str) -> int:
    if marker.isdigit():
        return joint_id(system, int(marker))
    own = _OWN_NAMES[system].get(marker.strip().lower())
    return own if own is not None else joint_id(system, marker)


def _text(channel: Mapping, key: str) -> str:
    """Return a channel's ``key`` as text: an empty or missing element (``<unit/>``: ``{}``, None) is ``""``."""
    value = channel.get(key)
    return value if isinstance(value, str) else ""


@dataclass(frozen=True)
class MocapLayout:
    """Where each joint's coordinates sit in a ``MoCap`` sample.

    Attributes
    ----------
    ids : ndarray of int, shape (N,)
        Joint ids, in the id space of ``system``.
    position_channels : ndarray of int, shape (N, 3)
        Channel index of each joint's X, Y, Z.
    confidence_channels : ndarray of int, shape (N,) or None
        Channel index of each joint's ``Confidence``, when every joint has one.
    scale : ndarray, shape (N, 3)
        Factor to metres per coordinate (from each channel's unit).
    """

    ids: np.ndarray
    position_channels: np.ndarray
    confidence_channels: np.ndarray | None
    scale: np.ndarray
    #: The joint system the ids belong to (the one the layout was read for).
    system: str | None = None

    @classmethod
    def from_channels(cls, channels: list[dict], system: str, channel_count: int | None = None) -> MocapLayout:
        """Read the XDF MoCap channel description (``marker``, ``type``, ``unit`` per channel).

        Parameters
        ----------
        channels : list of dict
            The stream's channel descriptions, in sample order.
        system : str
            The joint system the marker names belong to.
        channel_count : int, optional
            How many values a sample of the stream carries; a description of a channel past them
            is refused.

        Raises
        ------
        InputError
            A marker that is not a joint of ``system``, a unit that is not a length, a joint with an
            incomplete set of ``PositionX/Y/Z`` channels, or a position or confidence channel past
            ``channel_count``.
        """
        pos: dict[int, dict[str, int]] = {}
        conf: dict[int, int] = {}
        scale: dict[int, dict[str, float]] = {}
        order: list[int] = []
        for k, ch in enumerate(channels):
            if not isinstance(ch, Mapping):
                raise InputError(f"channel {k}: expected a channel description, got {type(ch).__name__}")
            kind, label = _text(ch, "type"), _text(ch, "label")
            if not (kind.startswith("Position") or kind == "Confidence"):
                continue
            if channel_count is not None and k >= channel_count:
                raise InputError(f"channel {k} ({label!r}) is described, but a sample carries {channel_count} channels")
            marker = _text(ch, "marker") or label.rsplit("_", 1)[0]
            j = _marker_id(system, marker)
            if j not in pos:
                pos[j], scale[j] = {}, {}
                order.append(j)
            if kind == "Confidence":
                conf[j] = k
                continue
            axis = kind[-1]
            unit = _text(ch, "unit").strip().lower()
            if unit not in _SCALE:
                raise InputError(f"channel {k} ({label!r}): unit {unit!r} is not a length")
            pos[j][axis], scale[j][axis] = k, _SCALE[unit]
        missing = [j for j in order if set(pos[j]) != {"X", "Y", "Z"}]
        if not order or missing:
            raise InputError(
                "the stream does not describe PositionX/Y/Z channels for every marker"
                + (f" (incomplete: joint ids {missing})" if missing else "")
            )
        ids = np.array(order, dtype=np.int64)
        pc = np.array([[pos[j][a] for a in "XYZ"] for j in order], dtype=np.int64)
        sc = np.array([[scale[j][a] for a in "XYZ"] for j in order])
        cc = np.array([conf[j] for j in order], dtype=np.int64) if len(conf) == len(order) else None
        return cls(ids, pc, cc, sc, system)

    def skeleton(self, sample: np.ndarray, stamp: float, frame_id: str) -> hf.Skeleton:
        """Return the skeleton of one sample (NaN coordinates stay NaN: unknown joints).

        Parameters
        ----------
        sample : ndarray
            One sample of the stream.
        stamp : float
            Its host stamp, seconds.
        frame_id : str
            The skeleton's frame.

        Returns
        -------
        Skeleton
            The skeleton, in metres, with the layout's system.
        """
        sample = np.asarray(sample, dtype=np.float64)
        pos = sample[self.position_channels] * self.scale
        conf = None if self.confidence_channels is None else sample[self.confidence_channels]
        return hf.Skeleton(self.ids, pos, stamp, frame_id, conf, system=self.system)


def channels_of(info) -> list[dict]:
    """Return the channel descriptions of a ``pylsl.StreamInfo``, in sample order.

    The ``desc/channels/channel`` entries of a ``pylsl.StreamInfo`` (``label``, ``marker``, ``type``,
    ``unit``; empty strings where absent), in sample order.

    Parameters
    ----------
    info : pylsl.StreamInfo
        The stream's description.

    Returns
    -------
    list of dict
        One per channel.
    """
    out = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty():
        out.append({k: ch.child_value(k) for k in ("label", "marker", "type", "unit")})
        ch = ch.next_sibling("channel")
    return out


async def skeleton_source(options: dict):
    """Yield a live-session source: skeletons from an LSL ``MoCap`` stream.

    Options: ``stream_name`` or ``source_id`` or ``stream_type`` (default ``MoCap``) to find the stream;
    ``system`` (``kinect`` or ``xsens``: how ``<marker>`` names map to ids; default ``kinect``);
    ``role`` (``reference``, the default, or ``moving``); ``stream`` (the item stream name, default
    ``markerless``); ``frame_id`` (default ``camera``); ``timeout`` (seconds to find the stream,
    default 10); ``scope`` and ``session_id`` (liblsl's discovery, see
    :func:`~hdtfusion.adapters.lsl.configure`).

    The sender's timestamps are mapped to host Unix time with ``ts + time_correction() + offset``
    (the correction refreshed every 5 s, ``offset = time.time() - local_clock()``).

    Parameters
    ----------
    options : dict
        The source's options (above) and its ``name``.

    Returns
    -------
    AsyncIterator of Item
        Clock items and skeletons.
    """
    where = f"sources.{options.get('name', 'lsl_skeleton')}"
    lsl = configure(options.get("scope"), options.get("session_id", "default"))
    role = options.get("role", "reference")
    if role not in ("reference", "moving"):
        raise ConfigError(f"expected reference or moving, got {role!r}", key=f"{where}.role")
    system = options.get("system", "kinect")
    if system not in ("kinect", "xsens"):
        raise ConfigError(f"expected kinect or xsens, got {system!r}", key=f"{where}.system")
    timeout = float(options.get("timeout", 10.0))
    loop = asyncio.get_running_loop()
    inlet = lsl.StreamInlet(await _resolve(lsl, options, timeout), max_buflen=10, recover=True)
    info = await loop.run_in_executor(None, lambda: inlet.info(timeout))
    layout = MocapLayout.from_channels(channels_of(info), system, info.channel_count())
    log.info("LSL skeleton stream %r: %d joints", info.name(), len(layout.ids))
    frame_id = str(options.get("frame_id", "camera"))
    stream = str(options.get("stream", "markerless"))
    offset = clock_offset(lsl)
    correction, refreshed = 0.0, -math.inf
    watch = ClockWatch(f"LSL clock of {info.name()!r} (s)")  # host = ts + correction + offset
    bad = 0
    pending: asyncio.Future | None = None  # the inlet call running in a worker thread

    async def call(fn):
        nonlocal pending
        pending = loop.run_in_executor(None, fn)
        return await pending

    try:
        while True:
            if time.monotonic() - refreshed > 5.0:
                correction = await call(lambda: inlet.time_correction(2.0))
                refreshed = time.monotonic()
                clock = watch.update(correction + offset, time.time())
                if clock is not None:
                    yield clock
            samples, stamps = await call(lambda: inlet.pull_chunk(0.02, 256))
            for sample, ts in zip(samples, stamps):
                try:
                    skel = layout.skeleton(sample, ts + correction + offset, frame_id)
                except (InputError, IndexError, ValueError) as exc:
                    bad += 1
                    log.warning("LSL %r: sample %d skipped (%s)", info.name(), bad, exc)
                    continue
                yield Item(stream, "skeleton", skel.stamp, skel, role)
    finally:
        # an inlet is not to be closed while a worker thread is still inside one of its calls
        if pending is not None and not pending.done():
            with contextlib.suppress(BaseException):
                await asyncio.wait_for(asyncio.shield(pending), 3.0)
        inlet.close_stream()


async def _resolve(lsl, options: dict, timeout: float):
    """Find the LSL stream a source asks for, within ``timeout`` seconds.

    The first stream with the ``source_id``, ``stream_name`` or ``stream_type`` asked for (in that
    order of preference; default type ``MoCap``), found in a worker thread within ``timeout``.
    """
    for prop in ("source_id", "stream_name", "stream_type"):
        if prop in options:
            value = options[prop]
            break
    else:
        prop, value = "stream_type", "MoCap"
    prop_name = {"source_id": "source_id", "stream_name": "name", "stream_type": "type"}[prop]
    loop = asyncio.get_running_loop()
    found = await loop.run_in_executor(None, lambda: lsl.resolve_byprop(prop_name, value, 1, timeout))
    if not found:
        raise TimeoutError(f"no LSL stream with {prop_name} = {value!r} within {timeout:g} s")
    return found[0]


def _check_skeleton_source(options: dict, key: str) -> dict:
    from hdtfusion import streams as S

    from ._common import SCOPES

    spec = {
        "stream_name": S.string,
        "source_id": S.string,
        "stream_type": S.string,
        "system": S.one_of("kinect", "xsens"),
        "role": S.one_of("reference", "moving"),
        "stream": S.string,
        "frame_id": S.string,
        "timeout": S.positive,
        "scope": S.one_of(*SCOPES),
        "session_id": S.string,
    }
    return S.check_options(options, spec, key)


skeleton_source.check_options = _check_skeleton_source  # type: ignore[attr-defined]
