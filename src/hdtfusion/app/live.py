"""A live session: sources -> streaming aligner -> recording, with one host clock.

``hdtfusion live --config session.yaml`` and ``hf.live.Session(config)`` (an async context manager)
start the configured sources, run the streaming aligner on the two skeleton streams, record every
item, restart a failing source with exponential backoff while the others go on, and stop every
source and close the recording on exit or Ctrl-C.

Sources and sinks are found by name. The core provides ``sim`` (a simulated session played in real
time or faster); adapters register theirs as entry points (groups ``hdtfusion.live_sources`` and
``hdtfusion.live_sinks`` in pyproject), so the core never imports an adapter.

Configuration (YAML)::

    session:
      duration: 60
      output: live.mcap             # the MCAP recording (extra mcap)
      status: true                  # the live terminal view
      foxglove: {host: 127.0.0.1, port: 8765}     # extra foxglove; loopback unless allow_remote
      lsl: {prefix: hdtfusion, scope: null}       # extra lsl; scope machine keeps it on this host
      ros2: {domain_id: 0, scope: machine}        # extra ros2: /tf, indicators, ... on a ROS 2 graph
    aligner: lab_default            # or a mapping of AlignerConfig fields
    sources:
      - {kind: sim, speed: 4.0, duration_s: 120}
      - {kind: mcap_replay, path: rec.mcap, speed: 1.0}
      - {kind: lsl_skeleton, stream_type: MoCap, system: kinect, role: reference}
      - {kind: xsens_udp, port: 9763}
      - {kind: polar_h10, address: "A0:9E:1A:12:34:56", ecg: true, hr: true}
      - {kind: plux, address: "BTH00:07:80:4D:2E:76", channels: {1: eda}, rate: 1000}
      - {kind: ros2, topic: /xsens/skeleton, type: hiros_skeleton_msgs/msg/StampedSkeleton, role: moving}

Every inertial (``moving``) skeleton that arrives once an estimate exists is mapped through it and
handed to the sinks as the aligned skeleton (``write_aligned``: MCAP ``/hdtfusion/aligned_skeleton``,
the LSL ``aligned`` outlet).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import heapq
import inspect
import logging
import math
import shutil
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import streams as S
from ..aligner import AlignmentStep, SkeletonAligner
from ..config import AlignerConfig, load_yaml
from ..errors import ConfigError
from ..outputs import SafeOutput, ended_normally
from ..skeleton import Skeleton
from ..streams import ClockMapping, ClockWatch, Item
from .indicators import ErgonomicsMonitor, PhysioMonitor

log = logging.getLogger(__name__)

__all__ = [
    "STARTED",
    "ClockMapping",
    "ClockWatch",
    "Item",
    "LiveConfig",
    "Session",
    "SourceSpec",
    "register_source",
    "run",
]

#: The line :func:`run` prints (with ``announce``) once the session runs and its signal handlers are in place.
STARTED = "session started: Ctrl-C, SIGTERM or SIGHUP ends it"


SourceFactory = Callable[[dict], AsyncIterator[Item]]
_SOURCES: dict[str, SourceFactory] = {}


def register_source(kind: str, factory: SourceFactory) -> None:
    """Make a source kind available to sessions (adapters do it through entry points)."""
    _SOURCES[kind] = factory


def _entry_points(group: str) -> dict:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=group)}


def _source_factory(kind: str, where: str) -> SourceFactory:
    if kind in _SOURCES:
        return _SOURCES[kind]
    eps = _entry_points("hdtfusion.live_sources")
    if kind not in eps:
        raise ConfigError(f"unknown source kind {kind!r}; known: {sorted(set(_SOURCES) | set(eps))}", key=where)
    try:
        factory = eps[kind].load()
    except ImportError as exc:
        raise ConfigError(f"source kind {kind!r} needs an optional dependency: {exc}", key=where) from exc
    _SOURCES[kind] = factory
    return factory


def _sink_class(name: str, key: str):
    """The sink class an adapter registers under ``name`` (entry point group ``hdtfusion.live_sinks``)."""
    eps = _entry_points("hdtfusion.live_sinks")
    if name not in eps:
        raise ConfigError(f"this needs the {name} extra (python -m pip install 'hdtfusion[{name}]')", key=key)
    try:
        return eps[name].load()
    except ImportError as exc:
        raise ConfigError(f"this needs the {name} extra: {exc}", key=key) from exc


@dataclass(frozen=True)
class SourceSpec:
    kind: str
    name: str
    options: dict


@dataclass(frozen=True)
class LiveConfig:
    """A validated session configuration (see the module docstring for the layout)."""

    sources: tuple[SourceSpec, ...]
    aligner: AlignerConfig = field(default_factory=AlignerConfig.lab_default)
    duration: float | None = None
    output: str | None = None
    status: bool = True
    max_backoff: float = 30.0
    foxglove: dict | None = None
    lsl: dict | None = None
    #: the live well-being indicators: ergonomics of the inertial skeleton (``step_s``,
    #: ``alert_after_s``) and HRV / EDA windows (``physio_window_s``, ``physio_step_s``); None: off
    wellbeing: dict | None = field(default_factory=dict)
    #: The workcell's zones (the top-level ``workcell:`` section), followed on the aligned skeleton.
    workcell: Any = None
    #: the ROS 2 sink's options (``session.ros2``: domain_id, scope, publish), None: off
    ros2: dict | None = None

    @classmethod
    def from_dict(cls, data: Any, path: str | None = None) -> LiveConfig:
        """Check a whole session configuration, each source's and sink's own options included,
        before anything starts: a mistake raises :class:`~hdtfusion.ConfigError` with its key path
        (``sources[0].sped``) and the file."""
        try:
            return cls._from_dict(data)
        except ConfigError as exc:
            if path is None or exc.path is not None:
                raise
            raise ConfigError(exc.message, key=exc.key, path=path) from exc

    @classmethod
    def _from_dict(cls, data: Any) -> LiveConfig:
        if not isinstance(data, Mapping):
            raise ConfigError("expected a mapping at the top level")
        unknown = set(data) - {"session", "aligner", "sources", "workcell"}
        if unknown:
            raise ConfigError(
                "unknown key (expected session, aligner, sources, workcell)", key=str(sorted(map(str, unknown))[0])
            )
        workcell = None
        if data.get("workcell") is not None:
            from ..workcell import Workcell

            workcell = Workcell.from_dict(data["workcell"])
        sess = data.get("session") or {}
        spec = {
            "duration": S.optional(S.positive),
            "output": S.optional(S.string),
            "status": S.boolean,
            "max_backoff": S.positive,
            "foxglove": S.anything,
            "lsl": S.anything,
            "ros2": S.anything,
            "wellbeing": S.anything,
        }
        sess = S.check_options(sess, spec, "session") if isinstance(sess, Mapping) else sess
        if not isinstance(sess, Mapping):
            raise ConfigError("expected a mapping", key="session")
        sinks = {}
        for name in ("foxglove", "lsl", "ros2"):
            opts = sess.get(name)
            if opts is True:
                opts = {}
            if opts is None or opts is False:
                continue
            if not isinstance(opts, Mapping):
                raise ConfigError("expected true or a mapping of options", key=f"session.{name}")
            sinks[name] = _sink_class(name, f"session.{name}").check_options(dict(opts), f"session.{name}")
        if sess.get("output") is not None:
            _sink_class("mcap", "session.output")
        wb = sess.get("wellbeing", True)
        if wb is True:
            wb = {}
        if wb is not False and wb is not None:
            spec = {
                "step_s": S.positive,
                "alert_after_s": S.positive,
                "physio_window_s": S.positive,
                "physio_step_s": S.positive,
            }
            wb = S.check_options(wb, spec, "session.wellbeing")
            if wb.get("physio_step_s", 5.0) > wb.get("physio_window_s", 60.0):
                raise ConfigError("expected physio_step_s <= physio_window_s", key="session.wellbeing.physio_step_s")
        else:
            wb = None
        aligner_data = data.get("aligner", "lab_default")
        if aligner_data == "lab_default":
            aligner = AlignerConfig()
        elif aligner_data == "original":
            aligner = AlignerConfig.original()
        else:
            try:
                aligner = AlignerConfig.from_dict(aligner_data)
            except ConfigError as exc:
                raise ConfigError(exc.message, key=f"aligner.{exc.key}" if exc.key else "aligner") from exc
        raw_sources = data.get("sources")
        if not isinstance(raw_sources, list) or not raw_sources:
            raise ConfigError("expected a non-empty list of sources", key="sources")
        specs = []
        names = set()
        for i, src in enumerate(raw_sources):
            where = f"sources[{i}]"
            if not isinstance(src, Mapping) or "kind" not in src:
                raise ConfigError("expected a mapping with a 'kind'", key=where)
            opts = {k: v for k, v in src.items() if k not in ("kind", "name")}
            factory = _source_factory(str(src["kind"]), f"{where}.kind")  # unknown kinds are refused here
            default_name = getattr(factory, "default_name", None)  # e.g. a ros2 source: after its topic
            name = str(src.get("name") or (default_name(opts) if default_name else src["kind"]))
            if name in names:
                raise ConfigError(f"two sources are named {name!r}; give them distinct 'name's", key=where)
            names.add(name)
            shared = getattr(factory, "session_options", None)  # e.g. a ros2 source: session.ros2's domain
            if shared is not None and isinstance(sess.get(shared[0]), Mapping):
                opts = {**{k: sess[shared[0]][k] for k in shared[1] if k in sess[shared[0]]}, **opts}
            check = getattr(factory, "check_options", None)
            if check is not None:
                check(opts, where)
            specs.append(SourceSpec(str(src["kind"]), name, opts))
        return cls(
            tuple(specs),
            aligner,
            sess.get("duration"),
            sess.get("output"),
            sess.get("status", True),
            sess.get("max_backoff", 30.0),
            sinks.get("foxglove"),
            sinks.get("lsl"),
            wb,
            workcell,
            sinks.get("ros2"),
        )

    @classmethod
    def from_yaml(cls, path) -> LiveConfig:
        return cls.from_dict(load_yaml(path, "session configuration"), path=str(path))


@dataclass
class StreamStats:
    """What the session saw of one stream: counts, stamps, and when its items arrived."""

    count: int = 0
    first: float = math.nan  # stamps (host Unix seconds) of the first and last item
    last: float = math.nan
    last_value: str = ""
    gaps: int = 0
    restarts: int = 0
    error: str = ""
    lag: float = 0.0  # seconds the source was behind its schedule with the last item (Item.late)
    arrivals: deque = field(default_factory=lambda: deque(maxlen=256))  # monotonic arrival times

    def rate(self) -> float:
        """Items per second as they arrived (the last 256), NaN before two."""
        return S.arrival_rate(self.arrivals)

    def pace(self) -> str:
        """The rate as text, or the count while there are too few items to tell a rate."""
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
        self._held: deque[tuple[Skeleton, float]] = deque()  # references waiting for the inertial stream
        #: How often the aligner started again because the reference stamps went back.
        self.restarts = 0
        self._start = time.time()
        self._duration: float | None = None
        self._signal: str | None = None
        #: The recording's :class:`~hdtfusion.outputs.SafeOutput` when :func:`run` made the session.
        self.recording: SafeOutput | None = None
        wb = self.config.wellbeing
        #: The live ergonomics and physiology (None when ``session.wellbeing`` is false).
        self.ergonomics = self.physiology = None
        if wb is not None:
            self.ergonomics = ErgonomicsMonitor(**{k: v for k, v in wb.items() if not k.startswith("physio_")})
            self.physiology = PhysioMonitor(wb.get("physio_window_s", 60.0), wb.get("physio_step_s", 5.0))
        #: The operator in the workcell's zones (None without a ``workcell:`` section).
        self.workcell = None
        if self.config.workcell is not None:
            from .workcell_live import WorkcellMonitor

            self.workcell = WorkcellMonitor(self.config.workcell, step_s=(wb or {}).get("step_s", 1.0))
        #: How the session ended ("complete", "stopped by the user", "interrupted", "failed: …"), once it has.
        self.ended: str | None = None

    async def __aenter__(self) -> Session:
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
                sinks.append(_sink_class(name, key)(*args, **kwargs))
        except BaseException:
            for s in sinks[0 if self._sink is None else 1 :]:
                with contextlib.suppress(Exception):
                    s.close("failed: the session did not start")
            raise
        self.sinks = sinks
        self._sink = _Fanout(sinks) if sinks else None
        for spec in self.config.sources:
            self._tasks.append(asyncio.ensure_future(self._run_source(spec)))
        return self

    async def __aexit__(self, exc_type, exc, tb) -> None:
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

    def _stop_on_signal(self, sig: signal.Signals, task: asyncio.Task | None) -> None:
        self._signal = sig.name
        log.warning("%s: stopping the session", sig.name)
        if task is not None:
            task.cancel()

    async def _run_source(self, spec: SourceSpec) -> None:
        factory = _source_factory(spec.kind, spec.name)
        delay = 1.0
        st = self.stats.setdefault(spec.name, StreamStats())
        while True:
            try:
                async for item in factory(dict(spec.options, name=spec.name)):
                    self._handle(spec.name, item)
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

    def _handle(self, source: str, item: Item) -> None:
        if item.kind == "clock":
            self.clocks[source] = item.payload
            m = item.payload
            log.info("%s: host = %.9g * %s + %.6f s", source, m.scale, m.clock, m.offset_s)
            if self._sink is not None:
                self._sink.write_item(source, item)
            return
        key = f"{source}/{item.stream}"
        st = self.stats.setdefault(key, StreamStats())
        st.count += 1
        if math.isnan(st.first):
            st.first = item.stamp
        st.last = item.stamp
        st.arrivals.append(time.monotonic())
        st.lag = item.late
        if item.kind == "skeleton":
            skel: Skeleton = item.payload
            if item.role == "reference":
                self._ref_frame = skel.frame_id
                self._last_ref_host = time.time()
                self._restart_if_back(skel.stamp)
                self._held.append((skel, time.monotonic()))
                self._release_references()
            elif item.role == "moving":
                self.aligner.push_moving(skel)
                self._last_moving_stamp = max(self._last_moving_stamp, skel.stamp)
                self._release_references()
                step = self.aligner.last_step  # its transform is the buffer's estimate now
                if step is not None and step.transform is not None:
                    self._aligned(source, skel, step.transform)
                if self.ergonomics is not None:  # after the aligned skeleton: a completed step costs ~0.6 ms
                    for out in self.ergonomics.push(skel):
                        self._handle("hdtfusion", out)
            st.last_value = f"{len(skel)} joints"
        elif item.kind == "indicators":
            st.last_value = ""
        elif item.kind == "signal":
            v = np.asarray(item.payload["values"])
            st.gaps += int(item.payload.get("gaps", 0))
            st.last_value = f"{v.reshape(v.shape[0], -1)[-1, 0]:.4g} {item.payload['unit']}" if v.size else ""
        if self._sink is not None:
            self._sink.write_item(source, item)
        if item.kind == "signal" and self.physiology is not None:  # after the raw chunk is recorded
            for out in self.physiology.push(source, item):
                self._handle("hdtfusion", out)

    #: A reference skeleton this many seconds older than the last one restarts the aligner (a replay
    #: that loops, a tracker restarted): without it, every later frame would be out of order.
    RESTART_S = S.RESTART_S

    #: Seconds a reference skeleton waits for the inertial stream to reach its stamp before it is
    #: aligned with what has come (the inertial stream stalled or ended).
    HOLD_S = 1.0

    def _release_references(self, everything: bool = False) -> None:
        """Hand the held reference skeletons to the aligner once the inertial stream has reached
        their stamps, so that each is paired as the whole recording would pair it, whatever the
        order in which the two streams' items arrive (two topics, two queues, one lagging); one
        held longer than :attr:`HOLD_S`, or all at the end, goes with what there is."""
        held = self._held
        now = time.monotonic()
        everything = everything or self.config.aligner.pairing == "latest"  # it pairs what came last
        while held and (everything or held[0][0].stamp <= self._last_moving_stamp or now - held[0][1] > self.HOLD_S):
            self.aligner.push_reference(held.popleft()[0])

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
        """The aligned inertial skeleton (this sample through the current estimate: one Transform per
        step, whose matrix is built once) to the sinks and the workcell."""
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
        """One line: the indicators (RULA and REBA, HRV and EDA, the alignment's health), never left
        out, and the streams' rates and last values, as many of those as ``width`` (characters)
        leaves room for: first without their last values, then as a count, then none, and then the
        indicators in their short form (``RULA 3 REBA 4 | HR 74 RMSSD 23 ms | ...``)."""
        line = ""
        for short in (False, True):
            keep = self._indicator_parts(short)
            for streams in self._stream_parts():
                line = " | ".join([*streams, *keep])
                if width is None or len(line) <= width:
                    return line
        return line if width is None else line[:width]

    def _indicator_parts(self, short: bool) -> list[str]:
        """The indicators' part of the status line, in full or in short."""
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
        """The streams' part of the status line, from the most detailed to none."""
        live = [(k, st) for k, st in sorted(self.stats.items()) if st.count or st.restarts]

        def extra(st: StreamStats) -> str:
            return (f" gaps {st.gaps}" if st.gaps else "") + (f" lag {st.lag:.1f} s" if st.lag > 0.5 else "")

        def restarts(key: str, st: StreamStats) -> list[str]:
            return [f"{key} restarts {st.restarts}"] if st.restarts else []

        yield [
            p
            for k, st in live
            for p in ([f"{k} {st.pace()} {st.last_value}{extra(st)}"] if st.count else []) + restarts(k, st)
        ]
        yield [p for k, st in live for p in ([f"{k} {st.pace()}{extra(st)}"] if st.count else []) + restarts(k, st)]
        lag = max((st.lag for _, st in live), default=0.0)
        yield [f"{len(live)} streams" + (f", lag {lag:.1f} s" if lag > 0.5 else "")] if live else []
        yield []

    async def wait(self, duration: float | None = None, status: bool = False) -> None:
        """Run until every source has ended, ``duration`` seconds have passed, or cancellation."""
        t0 = time.monotonic()
        self._duration = duration
        while True:
            if all(t.done() for t in self._tasks):
                return
            if duration is not None and time.monotonic() - t0 >= duration:
                return
            if status:  # one row of the terminal, rewritten in place (never wrapped onto a second row)
                width = shutil.get_terminal_size((100, 24)).columns - 1
                print("\r\x1b[K" + self.status_line(width), end="", file=sys.stderr, flush=True)
            await asyncio.sleep(0.25)


# --- the simulator as a live source -------------------------------------------------------------------
async def sim_source(options: dict) -> AsyncIterator[Item]:
    """A simulated session played at ``speed`` x real time, stamped in host time (``start_time`` =
    now): the markerless stream as ``reference``, the inertial one as ``moving``, and (unless
    ``physiology: false``) the worker's ECG and RR as a Polar H10 gives them (streams ``ecg``,
    ``rr``) and EDA as the PLUX does (``ch1_eda``)."""
    from .sim import ScenarioConfig, simulate

    opts = dict(options)
    speed = float(opts.pop("speed", 1.0))
    physiology_on = bool(opts.pop("physiology", True))
    opts.pop("name", None)
    fields = {f.name for f in dataclasses.fields(ScenarioConfig)}
    unknown = set(opts) - fields
    if unknown:
        raise ConfigError(f"unknown simulator option(s) {sorted(unknown)}", key="sources.sim")
    opts.setdefault("duration_s", 60.0)
    opts["start_time"] = time.time()
    # simulating takes a while: off the event loop, which goes on meanwhile
    session = await asyncio.get_running_loop().run_in_executor(None, simulate, ScenarioConfig(**opts))
    skeletons = (
        (stamp, "markerless" if ref else "inertial", "skeleton", skel, "reference" if ref else "moving")
        for stamp, ref, skel in session.events()
    )
    physiology = _physiology_events(session.physiology, opts["start_time"]) if physiology_on else iter(())
    t0 = wall0 = math.nan
    for stamp, stream, kind, payload, role in heapq.merge(skeletons, physiology, key=lambda e: e[0]):
        if math.isnan(t0):
            t0, wall0 = stamp, time.monotonic()
        due = (stamp - t0) / speed - (time.monotonic() - wall0)
        # behind schedule (overload): still yield to the loop, so the sinks, the status line and
        # Ctrl-C go on; the lag shows on the status line
        await asyncio.sleep(due if due > 0 else 0)
        yield Item(stream, kind, stamp, payload, role, max(-due, 0.0))


def _physiology_events(ph, start: float):
    """The simulated worker's signal chunks as ``(stamp, stream, kind, fields, role)``."""
    if ph is None:
        return iter(())
    return ((stamp, stream, "signal", fields, None) for stamp, stream, fields in ph.chunks(start))


def _check_sim(options: dict, key: str) -> dict:
    from .sim import ScenarioConfig

    spec: dict = {f.name: S.anything for f in dataclasses.fields(ScenarioConfig) if f.name != "start_time"}
    spec["speed"] = S.positive
    spec["physiology"] = S.boolean
    opts = S.check_options(options, spec, key)
    try:
        ScenarioConfig(**{k: v for k, v in opts.items() if k not in ("speed", "physiology")})
    except ConfigError as exc:
        raise ConfigError(exc.message, key=f"{key}.{exc.key}" if exc.key else key) from exc
    except TypeError as exc:
        raise ConfigError(str(exc), key=key) from exc
    return opts


sim_source.check_options = _check_sim  # type: ignore[attr-defined]
register_source("sim", sim_source)


class _Fanout:
    def __init__(self, sinks: list) -> None:
        self.sinks = sinks
        self.aligned_sinks = [s for s in sinks if hasattr(s, "write_aligned")]  # (the method is optional)

    def write_item(self, source: str, item: Item) -> None:
        for s in self.sinks:
            s.write_item(source, item)

    def write_step(self, step, frame_id: str) -> None:
        for s in self.sinks:
            s.write_step(step, frame_id)

    def write_aligned(self, source: str, skel: Skeleton) -> None:
        for s in self.aligned_sinks:
            s.write_aligned(source, skel)

    def close(self, ended: str = "complete") -> None:
        for s in self.sinks:
            try:
                takes_ended = "ended" in inspect.signature(s.close).parameters
            except (TypeError, ValueError):
                takes_ended = False
            with contextlib.suppress(Exception):
                s.close(ended) if takes_ended else s.close()


def run(
    config_path: str,
    *,
    duration: float | None = None,
    output: str | None = None,
    force: bool = False,
    announce: bool = True,
) -> Session:
    """Run a session from a YAML file until it ends, ``duration`` passes, Ctrl-C, SIGTERM or SIGHUP.

    The whole file is checked first (:meth:`LiveConfig.from_yaml`). The recording (``output``, or
    the file's ``session.output``) must not exist unless ``force``; it is written under its partial
    name (:class:`~hdtfusion.outputs.SafeOutput`) and renamed when the session ends normally: every
    source ended, the duration passed, or, with no duration, Ctrl-C or a signal stopped it (the way
    such a session ends). Interrupted before its duration, or failed, it keeps the partial name. Its
    metadata says how it ended either way. With ``announce``, where it records and the Foxglove
    address are printed when the session starts.

    Returns the :class:`Session`; ``session.ended`` says how it ended and ``session.recording`` is
    the :class:`~hdtfusion.outputs.SafeOutput` (None without a recording).
    """
    early = _EarlySignals()  # a SIGTERM or SIGHUP from now on stops the session, even before it starts
    try:
        return _run(config_path, duration, output, force, announce, early)
    finally:
        early.restore()


class _EarlySignals:
    """SIGTERM and SIGHUP handlers for the moments before the event loop runs: a signal that arrives
    while the session file is read and the session is built is kept, and stops the session as soon as
    it has started (so the recording is closed, never left half-written)."""

    SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))

    def __init__(self) -> None:
        self.received: signal.Signals | None = None
        self._previous: dict = {}
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._keep)

    def _keep(self, signum: int, frame: object) -> None:
        self.received = self.received or signal.Signals(signum)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _run(config_path, duration, output, force: bool, announce: bool, early: _EarlySignals) -> Session:
    cfg = LiveConfig.from_yaml(config_path)
    if output is not None:
        cfg = dataclasses.replace(cfg, output=str(S.string(output, "--output")))
    dur = duration if duration is not None else cfg.duration
    if dur is not None:
        dur = S.positive(dur, "--duration")
    target = SafeOutput(cfg.output, force=force) if cfg.output else None
    session = Session(dataclasses.replace(cfg, output=str(target.partial)) if target else cfg)
    session.recording = target

    async def main() -> None:
        loop = asyncio.get_running_loop()
        task = asyncio.current_task()
        for sig in (signal.SIGTERM, signal.SIGHUP):  # finalise the recording and stop the sources
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError, AttributeError):
                loop.add_signal_handler(sig, session._stop_on_signal, sig, task)
        async with session as s:
            if early.received is not None:
                session._stop_on_signal(early.received, task)
            if announce:
                if target is not None:
                    print(
                        f"recording to {target.partial} (renamed {target.path} when the session ends)", file=sys.stderr
                    )
                for sink in s.sinks:
                    if getattr(sink, "url", None):
                        print(f"Foxglove: open {sink.url}", file=sys.stderr)
                    if getattr(sink, "notice", None):
                        print(sink.notice, file=sys.stderr)
                print(STARTED, file=sys.stderr, flush=True)
            try:
                await s.wait(dur, status=cfg.status)
            finally:
                if cfg.status:
                    print(file=sys.stderr)

    try:
        asyncio.run(main())
    except (KeyboardInterrupt, asyncio.CancelledError):
        if session.ended is None or session.ended == "complete":
            session.ended = "stopped by the user" if dur is None else "interrupted"
    finally:
        if target is not None:
            target.finish(ended_normally(session.ended or "failed"))
    return session
