"""Live-session plumbing for MCAP: replaying a recording as a source, and recording a session."""

from __future__ import annotations

import asyncio
import heapq
import logging
import math
import time

import hdtfusion as hf
from hdtfusion.streams import ClockMapping, Item, StampGuard

from .reader import guess_skeleton_topics, read_skeletons
from .recorder import Recorder

log = logging.getLogger(__name__)


async def replay_source(options: dict):
    """Play a recording's two skeleton streams as a live source.

    Play the two skeleton streams of a recording at ``speed`` x real time, stamps mapped to the host
    clock (``host = recorded + offset``, logged). Options: ``path``, ``speed`` (1.0),
    ``reference_topic``, ``moving_topic`` (guessed when absent).
    """
    path = options["path"]
    speed = float(options.get("speed", 1.0))
    ref_t, mov_t = guess_skeleton_topics(path, options.get("reference_topic"), options.get("moving_topic"))
    # each stream through its own stamp guard before the merge: one frame stamped 1e6 s ahead made the
    # replay sleep until then (and heapq.merge put the rest of its stream after it)
    guards = {ref_t: StampGuard(), mov_t: StampGuard()}
    merged = heapq.merge(
        ((s.stamp, 1, s) for s in guards[ref_t].passing((s.stamp, s) for s in read_skeletons(path, ref_t))),
        ((s.stamp, 0, s) for s in guards[mov_t].passing((s.stamp, s) for s in read_skeletons(path, mov_t))),
        key=lambda e: (e[0], e[1]),
    )
    try:
        async for item in _paced(merged, speed, path):
            yield item
    finally:
        for topic, g in guards.items():
            if g.outliers:
                log.warning("replaying %s: %d frame(s) of %s stamped out of line left out", path, g.outliers, topic)


async def _paced(merged, speed: float, path):
    """Yield the merged frames as live items at ``speed`` times their recorded pace."""
    t0 = wall0 = offset = math.nan
    for stamp, kind, skel in merged:
        if math.isnan(t0):
            t0, wall0 = stamp, time.monotonic()
            offset = time.time() - stamp
            log.info("replaying %s: host time = recorded time + %.3f s", path, offset)
            # host = t0 + offset + (stamp - t0) / speed
            yield Item(
                "clock", "clock", t0 + offset, ClockMapping("recorded stamp", t0 + offset - t0 / speed, 1 / speed)
            )
        due = (stamp - t0) / speed - (time.monotonic() - wall0)
        await asyncio.sleep(due if due > 0 else 0)  # behind schedule: still yield to the loop
        host = t0 + offset + (stamp - t0) / speed
        s = hf.Skeleton(
            skel.ids,
            skel.positions,
            host,
            skel.frame_id,
            skel.confidences,
            skel.skeleton_id,
            system=skel.system,
            check=False,
        )
        role = "reference" if kind else "moving"
        yield Item("markerless" if kind else "inertial", "skeleton", host, s, role, max(-due, 0.0))


def _check_replay(options: dict, key: str) -> dict:
    from hdtfusion import streams as S

    from .reader import open_recording

    spec = {"path": S.string, "speed": S.positive, "reference_topic": S.string, "moving_topic": S.string}
    opts = S.check_options(options, spec, key)
    if "path" not in opts:
        raise hf.ConfigError("missing the recording to replay", key=f"{key}.path")
    try:
        open_recording(opts["path"])[1].close()
    except hf.HdtfusionError as exc:
        raise hf.ConfigError(str(exc), key=f"{key}.path") from exc
    return opts


def _replay_frames(options: dict) -> set[str]:
    """Return the frame of the recording's first reference skeleton (the replay's reference frame)."""
    ref_t, _ = guess_skeleton_topics(options["path"], options.get("reference_topic"), options.get("moving_topic"))
    first = next(iter(read_skeletons(options["path"], ref_t)), None)
    return set() if first is None else {first.frame_id}


replay_source.check_options = _check_replay  # type: ignore[attr-defined]
replay_source.frames = _replay_frames  # type: ignore[attr-defined]


class MessageSink:
    """A live session's sink over a :class:`~.typed.MessageWriter`.

    Skeletons on ``/<source>/<stream>``, signals as SignalChunk, every alignment step on
    ``/hdtfusion/alignment``, the estimate on ``/tf`` (markerless frame <- ``inertial``) and each
    inertial skeleton through the current estimate on ``/hdtfusion/aligned_skeleton``.

    ``categories`` keeps only some of them (None: all): ``inputs`` (the sources' items),
    ``indicators`` (what hdtfusion computes: ergonomics, HRV, EDA, workcell, alerts), ``alignment``,
    ``tf`` and ``aligned_skeleton``.
    """

    CATEGORIES = ("inputs", "indicators", "alignment", "tf", "aligned_skeleton")

    def __init__(self, rec, categories=None) -> None:
        self.rec = rec
        self.categories = frozenset(self.CATEGORIES if categories is None else categories)

    def write_item(self, source: str, item: Item) -> None:
        """Record one item (inputs, or hdtfusion's own indicators), as the categories ask."""
        if ("indicators" if source == "hdtfusion" else "inputs") not in self.categories:
            return
        topic = f"/{source}/{item.stream}"
        if item.kind == "skeleton":
            self.rec.write_skeleton(topic, item.payload)
        elif item.kind == "signal":
            self.rec.write_signal(topic, **item.payload)
        elif item.kind == "indicators":
            p = item.payload
            self.rec.write_indicators(topic, item.stamp, p["names"], p["values"], source=p.get("source", ""))
        elif item.kind == "marker":  # an alert: its numbers, with the text as the source
            p = item.payload
            names = [k for k in p if k != "text"]
            self.rec.write_indicators(topic, item.stamp, names, [p[k] for k in names], source=p["text"])
        elif item.kind == "clock":  # host = scale * clock + offset, set at host time item.stamp
            m = item.payload
            self.rec.write_signal(
                topic,
                sensor=f"clock mapping: host = scale * {m.clock} + offset",
                unit="s",
                stamps=[item.stamp],
                values=[[m.offset_s, m.scale]],
                sample_rate=0.0,
            )

    def write_aligned(self, source: str, skel) -> None:
        """Record the aligned skeleton, when asked for."""
        if "aligned_skeleton" in self.categories:
            self.rec.write_skeleton("/hdtfusion/aligned_skeleton", skel)

    def write_step(self, step, frame_id: str) -> None:
        """Record an alignment step and, when aligned, its transform on ``/tf``."""
        if "alignment" in self.categories:
            self.rec.write_alignment_step("/hdtfusion/alignment", step, frame_id)
        if "tf" in self.categories and step.transform is not None and step.skipped is None:
            self.rec.write_transforms([(frame_id or "markerless", "inertial", step.transform)], step.stamp)

    def close(self, ended: str = "complete") -> None:
        """Close the writer, saying how the session ended."""
        close = getattr(self.rec, "close", None)
        if close is not None:
            close(ended=ended)


class McapSink(MessageSink):
    """Records a live session (everything :class:`MessageSink` writes) to an MCAP file."""

    def __init__(self, path) -> None:
        super().__init__(Recorder(path))
