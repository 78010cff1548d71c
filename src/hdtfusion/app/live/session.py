"""The running session: :class:`Session`, its streams' :class:`StreamStats`, and the sinks' :class:`Fanout`."""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import logging
import math
import shutil
import signal
import sys
import time
from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ... import streams as S
from ...aligner import AlignmentStep, SkeletonAligner
from ...outputs import SafeOutput
from ...skeleton import Skeleton
from ...streams import ClockMapping, Item
from ..indicators import ErgonomicsMonitor, PhysioMonitor
from .config import LiveConfig, SourceSpec
from .plugins import sink_class, source_factory

log = logging.getLogger(__name__)

__all__ = ["Fanout", "Session", "StreamStats"]


@dataclass
class StreamStats:
    """What the session saw of one stream: counts, stamps, and when its items arrived."""

    count: int = 0
    first: float = math.nan  # stamps (host Unix seconds) of the first and last item
    last: float = math.nan
    last_value: str = ""
    gaps: int = 0
    restarts: int = 0
    #: Items the session could not handle (logged and skipped; the stream went on).
    skipped: int = 0
    #: Items dropped because their stamp was an isolated outlier (:class:`hdtfusion.streams.StampGuard`).
    outliers: int = 0
    #: Messages the source dropped, the oldest first, because they came faster than it was read.
    dropped: int = 0
    error: str = ""
    lag: float = 0.0  # seconds the source was behind its schedule with the last item (Item.late)
    arrivals: deque = field(default_factory=lambda: deque(maxlen=256))  # monotonic arrival times

    def rate(self) -> float:
        """Items per second as they arrived (the last 256), NaN before two.

        Returns
        -------
        float
            As above.
        """
        return S.arrival_rate(self.arrivals)

    def pace(self) -> str:
        """Return the rate as text, or the count while there are too few items to tell a rate.

        Returns
        -------
        str
            As above.
        """
        rate = self.rate()
        return f"{rate:5.1f} Hz" if rate == rate else f"{self.count} item(s)"


class Session:
    """Run a live session; see the module docstring.

    Parameters
    ----------
    config : LiveConfig or mapping
    sink : hdtfusion.streams.Sink, optional
        One more sink beside those the configuration names: ``write_item(source, item)`` for every
        item, ``write_step(step, frame_id)`` for every alignment step, ``write_aligned(source,
        skeleton)`` when it has that method, and ``close(ended)`` at the end (see
        :class:`hdtfusion.streams.Sink`). The configuration's sinks are an MCAP recording when
        ``session.output`` is set (extra ``mcap``), Foxglove and LSL.
    """

    def __init__(self, config: LiveConfig | Mapping, sink: Any = None) -> None:
        self.config = config if isinstance(config, LiveConfig) else LiveConfig.from_dict(config)
        self.aligner = SkeletonAligner(self.config.aligner, on_step=self._on_step)
        self.stats: dict[str, StreamStats] = {}
        self.clocks: dict[str, ClockMapping] = {}  # each source's latest clock mapping
        self.steps = 0
        self._sink = sink
        self.sinks: list = []
        self._tasks: list[asyncio.Task] = []
        self._ref_frame = ""
        self._last_ref_host = math.nan
        self._last_ref_stamp = -math.inf
        self._last_moving_stamp = -math.inf
        # reference frame sets (the bodies of one stamp) waiting for the inertial stream, with the
        # host time each came; the newest stays open for more bodies of its stamp until an item
        # of another stamp or an inertial one comes
        self._held: deque[tuple[list[Skeleton], float]] = deque()
        self._open = False
        #: One guard per stream: an isolated absurd stamp is dropped, a clock that jumped is followed.
        self._guards: dict[str, S.StampGuard] = {}
        #: How often the aligner started again because the reference stamps went back.
        self.restarts = 0
        #: Reference skeletons aligned after :attr:`HOLD_S` without the inertial stream reaching
        #: their stamps (paired with the inertial samples there were, as the stream's end pairs them).
        self.unwaited = 0
        self._start = time.time()
        self._last_plain = -math.inf
        self._duration: float | None = None
        self._signal: str | None = None
        #: The recording's :class:`~hdtfusion.outputs.SafeOutput` when :func:`run` made the session.
        self.recording: SafeOutput | None = None
        wb = self.config.wellbeing
        #: The live ergonomics and physiology (None when ``session.wellbeing`` is false).
        self.ergonomics = self.physiology = None
        if wb is not None:
            heart = {k: wb[k] for k in ("hr_rest", "hr_max", "age") if k in wb}
            self.ergonomics = ErgonomicsMonitor(
                **{k: v for k, v in wb.items() if not k.startswith("physio_") and k not in heart}
            )
            self.physiology = PhysioMonitor(wb.get("physio_window_s", 60.0), wb.get("physio_step_s", 5.0), **heart)
        #: The operator in the workcell's zones (None without a ``workcell:`` section).
        self.workcell = None
        if self.config.workcell is not None:
            from ..workcell_live import WorkcellMonitor

            self.workcell = WorkcellMonitor(self.config.workcell, step_s=(wb or {}).get("step_s", 1.0))
        #: How the session ended ("complete", "stopped by the user", "interrupted", "failed: …"), once it has.
        self.ended: str | None = None

    async def __aenter__(self) -> Session:
        """Start the sinks (the recording last), then the sources."""
        sinks = [] if self._sink is None else [self._sink]
        wanted: list[tuple[str, str, tuple, dict]] = []
        if self.config.foxglove is not None:
            wanted.append(("foxglove", "session.foxglove", (), self.config.foxglove))
        if self.config.lsl is not None:
            wanted.append(("lsl", "session.lsl", (), self.config.lsl))
        if self.config.ros2 is not None:
            wanted.append(("ros2", "session.ros2", (), self.config.ros2))
        if self.config.output:  # last: no file is opened unless every other sink started
            wanted.append(("mcap", "session.output", (self.config.output,), {}))
        try:
            for name, key, args, kwargs in wanted:
                sinks.append(sink_class(name, key)(*args, **kwargs))
        except BaseException:
            for s in sinks[0 if self._sink is None else 1 :]:
                with contextlib.suppress(Exception):
                    s.close("failed: the session did not start")
            raise
        self.sinks = sinks
        self._sink = Fanout(sinks) if sinks else None
        for spec in self.config.sources:
            self._tasks.append(asyncio.ensure_future(self._run_source(spec)))
        return self

    async def __aexit__(self, exc_type, exc, tb) -> None:
        """Stop the sources, flush the aligner and close the sinks, saying how the session ended."""
        if exc_type is None:
            ended = self.ended or "complete"
        elif issubclass(exc_type, (asyncio.CancelledError, KeyboardInterrupt)):
            by = f"by {self._signal}" if self._signal else "by the user"
            ended = f"stopped {by}" if self._duration is None else f"interrupted {by}"
        else:
            ended = f"failed: {exc_type.__name__}: {exc}"
        self.ended = ended
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(BaseException):
                await t
        self._release_references(everything=True)
        self.aligner.flush()
        if self._sink is not None:
            self._sink.close(ended)

    def stop_on_signal(self, sig: signal.Signals, task: asyncio.Task | None) -> None:
        """Stop the session on a signal (named in how it ended).

        Parameters
        ----------
        sig : signal.Signals
            The signal.
        task : asyncio.Task, optional
            The task to cancel.
        """
        self._signal = sig.name
        log.warning("%s: stopping the session", sig.name)
        if task is not None:
            task.cancel()

    async def _run_source(self, spec: SourceSpec) -> None:
        factory = source_factory(spec.kind, spec.name)
        delay = 1.0
        st = self.stats.setdefault(spec.name, StreamStats())
        while True:
            try:
                async for item in factory(dict(spec.options, name=spec.name)):
                    for ok in self._in_line(spec.name, item):
                        try:
                            self._handle(spec.name, ok)
                        except Exception as exc:  # one bad item: logged and skipped, the stream goes on
                            self._skip(st, spec.name, ok, exc)
                    delay = 1.0
                log.info("source %s ended", spec.name)
                return
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                st.restarts += 1
                st.error = f"{type(exc).__name__}: {exc}"
                log.warning("source %s failed (%s); restarting in %.0f s", spec.name, st.error, delay)
                await asyncio.sleep(delay)
                delay = min(delay * 2, self.config.max_backoff)

    #: Skipped items of a source that are logged one by one; after them, every thousandth.
    LOGGED_SKIPS = 5

    def _skip(self, st: StreamStats, source: str, item: Item, exc: Exception) -> None:
        """Count and log an item the session could not handle; the source keeps running."""
        st.skipped += 1
        st.error = f"{type(exc).__name__}: {exc}"
        if st.skipped <= self.LOGGED_SKIPS or st.skipped % 1000 == 0:
            stream = getattr(item, "stream", "?")
            stamp = getattr(item, "stamp", math.nan)
            log.warning(
                "source %s: a %s item at %s could not be handled (%s); skipped (%d so far)",
                source,
                stream,
                stamp,
                st.error,
                st.skipped,
            )

    def _in_line(self, source: str, item: Item) -> list[Item]:
        """Return the items of ``source`` that pass its stream's :class:`~hdtfusion.streams.StampGuard` now."""
        if item.kind == "clock" or not isinstance(item.stamp, (int, float)):
            return [item]
        key = f"{source}/{item.stream}"
        guard = self._guards.get(key)
        if guard is None:
            guard = self._guards[key] = S.StampGuard()
        before = guard.outliers, guard.jumps
        out = guard.push(item.stamp, item)
        if guard.outliers != before[0]:
            st = self.stats.setdefault(key, StreamStats())
            st.outliers = guard.outliers
            if st.outliers <= self.LOGGED_SKIPS or st.outliers % 1000 == 0:
                log.warning("%s: a stamp out of line with the stream was dropped (%d so far)", key, st.outliers)
        if guard.jumps != before[1]:
            log.warning("%s: the stream's clock jumped to %.3f s (%d items in line with it)", key, item.stamp, len(out))
        return out

    def _handle(self, source: str, item: Item) -> None:
        if item.kind == "clock":
            self.clocks[source] = item.payload
            m = item.payload
            log.info("%s: host = %.9g * %s + %.6f s", source, m.scale, m.clock, m.offset_s)
        else:
            st = self._count(f"{source}/{item.stream}", item)
            if item.kind == "skeleton":
                self._on_skeleton(source, item)
                st.last_value = f"{len(item.payload)} joints"
            elif item.kind == "signal":
                v = np.asarray(item.payload["values"])
                st.gaps += int(item.payload.get("gaps", 0))
                st.last_value = f"{v.reshape(v.shape[0], -1)[-1, 0]:.4g} {item.payload['unit']}" if v.size else ""
        if self._sink is not None:
            self._sink.write_item(source, item)
        if item.kind == "signal" and self.physiology is not None:  # after the raw chunk is recorded
            for out in self.physiology.push(source, item):
                self._handle("hdtfusion", out)

    def _count(self, key: str, item: Item) -> StreamStats:
        """Count an item in its stream's statistics (made on its first item)."""
        st = self.stats.setdefault(key, StreamStats())
        st.count += 1
        if math.isnan(st.first):
            st.first = item.stamp
        st.last = item.stamp
        st.arrivals.append(time.monotonic())
        st.lag = item.late
        st.dropped = max(st.dropped, item.dropped)
        return st

    def _on_skeleton(self, source: str, item: Item) -> None:
        """Handle a skeleton: hold a reference one, align and score an inertial one.

        A reference skeleton waits for the inertial stream; an inertial one is aligned and scored.
        """
        skel: Skeleton = item.payload
        if item.role == "reference":
            self._ref_frame = skel.frame_id
            self._last_ref_host = time.time()
            self._restart_if_back(skel.stamp)
            held = self._held
            if self._open and held and held[-1][0][0].stamp == skel.stamp:
                held[-1][0].append(skel)  # another body seen at that stamp
            else:
                held.append(([skel], self.clock()))
                self._open = True
            self._release_references()
        elif item.role == "moving":
            self._open = False  # the inertial stream went on: the frame set is whole
            self.aligner.push_moving(skel)
            self._last_moving_stamp = max(self._last_moving_stamp, skel.stamp)
            self._release_references()
            step = self.aligner.last_step  # its transform is the buffer's estimate now
            if step is not None and step.transform is not None:
                self._aligned(source, skel, step.transform)
            if self.ergonomics is not None:  # after the aligned skeleton: a completed step costs ~0.6 ms
                for out in self.ergonomics.push(skel):
                    self._handle("hdtfusion", out)

    #: A reference skeleton this many seconds older than the last one restarts the aligner (a replay
    #: that loops, a tracker restarted): without it, every later frame would be out of order.
    RESTART_S = S.RESTART_S

    #: Seconds a reference skeleton waits for the inertial stream to reach its stamp before it is
    #: aligned with what has come (the inertial stream stalled or ended).
    HOLD_S = 1.0

    #: The host clock that wait is measured on.
    clock = staticmethod(time.monotonic)

    def _release_references(self, everything: bool = False) -> None:
        """Hand the held reference skeletons to the aligner when their time has come.

        Hand the held reference skeletons to the aligner once the inertial stream has reached
        their stamps, so that each is paired as the whole recording would pair it, whatever the
        order in which the two streams' items arrive (two topics, two queues, one lagging); one
        held longer than :attr:`HOLD_S`, or all at the end, goes with what there is.
        """
        held = self._held
        now = self.clock()
        everything = everything or self.config.aligner.pairing == "latest"  # it pairs what came last
        while held and (everything or held[0][0][0].stamp <= self._last_moving_stamp or now - held[0][1] > self.HOLD_S):
            if self._open and len(held) == 1 and not everything:
                return  # more bodies of its stamp may come
            bodies = held.popleft()[0]
            skel = bodies[0]
            if not everything and self._last_moving_stamp < skel.stamp and self._last_moving_stamp > -math.inf:
                self.unwaited += 1
                if self.unwaited == 1 or self.unwaited % 1000 == 0:
                    log.warning(
                        "%d reference skeleton(s) aligned without waiting more: the inertial stream is %.1f s behind",
                        self.unwaited, skel.stamp - self._last_moving_stamp,
                    )  # fmt: skip
            self.aligner.push_reference(bodies)
        if not held:
            self._open = False

    def _restart_if_back(self, stamp: float) -> None:
        last = self._last_ref_stamp
        self._last_ref_stamp = stamp
        if stamp < last - self.RESTART_S:
            log.warning("the reference stamps went back %.1f s: the aligner starts again", last - stamp)
            self._release_references(everything=True)
            self.aligner.flush()
            self.aligner = SkeletonAligner(self.config.aligner, on_step=self._on_step)
            self._last_moving_stamp = -math.inf
            self.restarts += 1

    def _aligned(self, source: str, skel: Skeleton, T: Any) -> None:
        """Send the aligned inertial skeleton to the sinks and the workcell.

        The aligned inertial skeleton (this sample through the current estimate: one Transform per
        step, whose matrix is built once) to the sinks and the workcell.
        """
        wants = self._sink is not None and self._sink.aligned_sinks
        if not wants and self.workcell is None:
            return
        aligned = skel.transformed(T, self._ref_frame or "world")
        if wants:
            self._sink.write_aligned(source, aligned)
        if self.workcell is not None:
            up = None if self.workcell.workcell.up is not None else T.rotation[:, 2]  # the suit's z: the vertical
            level = self.ergonomics.last.get("rula_action_level") if self.ergonomics is not None else None
            for out in self.workcell.push(aligned, up=up, rula_level=level):
                self._handle("hdtfusion", out)

    def _on_step(self, step: AlignmentStep) -> None:
        self.steps += 1
        if self._sink is not None:
            self._sink.write_step(step, self._ref_frame)

    def status_line(self, width: int | None = None) -> str:
        """Return the status line, fitted to ``width`` characters.

        One line: the indicators (RULA and REBA, HRV and EDA, the alignment's health), never left
        out, and the streams' rates and last values, as many of those as ``width`` (characters)
        leaves room for: first without their last values, then as a count, then none, and then the
        indicators in their short form (``RULA 3 REBA 4 | HR 74 RMSSD 23 ms | ...``).

        Parameters
        ----------
        width : int, optional
            Characters available.

        Returns
        -------
        str
            The line.
        """
        parts: list[str] = []
        for short in (False, True):
            keep = self._indicator_parts(short)
            for streams in self._stream_parts():
                parts = [*streams, *keep]
                line = " | ".join(parts)
                if width is None or len(line) <= width:
                    return line
        return _fit(parts, width or 0)

    def _indicator_parts(self, short: bool) -> list[str]:
        """Return the indicators' part of the status line, in full or in short."""
        keep = []
        ergo = self.ergonomics.last if self.ergonomics is not None else {}
        if ergo:
            alerts = self.ergonomics.alerts if self.ergonomics is not None else 0
            scores = f"RULA {ergo['rula_grand']:.0f}" + (" " if short else ", ") + f"REBA {ergo['reba_final']:.0f}"
            keep.append(("" if short else "ergonomics: ") + scores + (f", ALERTS {alerts}" if alerts else ""))
        zone = self.workcell.status() if self.workcell is not None else ""
        if zone:
            keep.append(zone)
        physio = self.physiology.status(short=short) if self.physiology is not None else ""
        if physio:
            keep.append(physio)
        step = self.aligner.last_step
        if step is not None:
            since = time.time() - self._last_ref_host
            rms = "-" if math.isnan(step.rms) else f"{100 * step.rms:.1f} cm"
            if short:
                keep.append(f"align {rms}, {step.n_clusters} cl, camera {since:.1f} s ago")
            else:
                keep.append(f"align: rms {rms}, clusters {step.n_clusters}, markerless {since:.1f} s ago")
        return keep

    def _stream_parts(self) -> Iterator[list[str]]:
        """Yield the streams' part of the status line, from the most detailed to none."""
        live = [(k, st) for k, st in sorted(self.stats.items()) if st.count or st.restarts or st.skipped or st.outliers]

        def extra(st: StreamStats) -> str:
            return (f" gaps {st.gaps}" if st.gaps else "") + (f" lag {st.lag:.1f} s" if st.lag > 0.5 else "")

        def troubles(key: str, st: StreamStats) -> list[str]:
            return (
                ([f"{key} restarts {st.restarts}"] if st.restarts else [])
                + ([f"{key} skipped {st.skipped}"] if st.skipped else [])
                + ([f"{key} outliers {st.outliers}"] if st.outliers else [])
                + ([f"{key} dropped {st.dropped}"] if st.dropped else [])
            )

        yield [
            p
            for k, st in live
            for p in ([f"{k} {st.pace()} {st.last_value}{extra(st)}"] if st.count else []) + troubles(k, st)
        ]
        yield [p for k, st in live for p in ([f"{k} {st.pace()}{extra(st)}"] if st.count else []) + troubles(k, st)]
        lag = max((st.lag for _, st in live), default=0.0)
        yield [f"{len(live)} streams" + (f", lag {lag:.1f} s" if lag > 0.5 else "")] if live else []
        yield []

    async def wait(self, duration: float | None = None, status: bool = False) -> None:
        """Run until every source has ended, ``duration`` seconds have passed, or cancellation.

        Parameters
        ----------
        duration : float, optional
            Seconds to run at most.
        status : bool
            Keep the status line on the terminal.
        """
        t0 = time.monotonic()
        self._duration = duration
        while True:
            if all(t.done() for t in self._tasks):
                return
            if duration is not None and time.monotonic() - t0 >= duration:
                return
            if status:
                self._show_status()
            await asyncio.sleep(0.25)

    #: Seconds between two status lines when stderr is not a terminal (a file or a pipe).
    PLAIN_STATUS_S = 10.0

    def _show_status(self) -> None:
        """Rewrite the status line in place on a terminal (one row, never wrapped); else a plain line at times."""
        if sys.stderr.isatty():
            width = shutil.get_terminal_size((100, 24)).columns - 1
            print("\r\x1b[K" + self.status_line(width), end="", file=sys.stderr, flush=True)
            return
        now = time.monotonic()
        if now - self._last_plain >= self.PLAIN_STATUS_S:
            line = self.status_line()
            if line:  # nothing to say before the first items
                self._last_plain = now
                print(line, file=sys.stderr, flush=True)


def _fit(parts: list[str], width: int) -> str:
    """Return the parts joined by `` | `` as far as whole ones fit in ``width``, then ``…`` (a word is never cut)."""
    line = ""
    for p in parts:
        longer = f"{line} | {p}" if line else p
        if len(longer) > width - 2:
            break
        line = longer
    if not line:  # not even the first part: its words that fit
        for word in parts[0].split(" ") if parts else []:
            longer = f"{line} {word}" if line else word
            if len(longer) > width - 2:
                break
            line = longer
    return f"{line} …" if line else "…"[:width]


class Fanout:
    """Several sinks as one: each call goes to every sink (``write_aligned`` to those that have it)."""

    def __init__(self, sinks: list) -> None:
        self.sinks = sinks
        self.aligned_sinks = [s for s in sinks if hasattr(s, "write_aligned")]  # (the method is optional)

    def write_item(self, source: str, item: Item) -> None:
        """Hand an item to every sink.

        Parameters
        ----------
        source : str
            The source's name.
        item : Item
            The item.
        """
        for s in self.sinks:
            s.write_item(source, item)

    def write_step(self, step, frame_id: str) -> None:
        """Hand an alignment step to every sink.

        Parameters
        ----------
        step : AlignmentStep
            The step.
        frame_id : str
            The markerless skeleton's frame.
        """
        for s in self.sinks:
            s.write_step(step, frame_id)

    def write_aligned(self, source: str, skel: Skeleton) -> None:
        """Hand the aligned skeleton to the sinks that take it.

        Parameters
        ----------
        source : str
            The source's name.
        skel : Skeleton
            The aligned skeleton.
        """
        for s in self.aligned_sinks:
            s.write_aligned(source, skel)

    def close(self, ended: str = "complete") -> None:
        """Close every sink (telling those that take it how the session ended).

        Parameters
        ----------
        ended : str
            How the session ended.
        """
        for s in self.sinks:
            try:
                takes_ended = "ended" in inspect.signature(s.close).parameters
            except (TypeError, ValueError):
                takes_ended = False
            with contextlib.suppress(Exception):
                s.close(ended) if takes_ended else s.close()
