"""``hdtfusion align``: align the two skeleton streams of a recording into a new recording.

The job reads the source once (:func:`hdtfusion.adapters.mcap_io.iter_raw`), copies every
message, feeds the two skeleton streams to the aligner in recorded order (or collects them for
:func:`hdtfusion.align_sequence` with ``batch``), and writes the estimate and the aligned skeleton
through the crash-safe :class:`~hdtfusion.adapters.mcap_io.Recorder`.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from dataclasses import replace as replaced
from pathlib import Path
from typing import Any

import numpy as np

import hdtfusion as hf

from ..joints import XSENS_BONES, system_of
from ..progress import Progress

log = logging.getLogger(__name__)

__all__ = ["ALIGNMENT_TOPICS", "AlignSummary", "align_recording"]

#: The topics an alignment writes (with its ``/tf`` transforms); ``--force`` replaces these only.
ALIGNMENT_TOPICS = ("/hdtfusion/alignment", "/hdtfusion/aligned_skeleton", "/hdtfusion/aligned_markers")


def suit_topics(moving_topic: str, operator: str | None = None) -> tuple[str, str, str]:
    """Return the output topics of one suit of several: :data:`ALIGNMENT_TOPICS` under the suit's name.

    The operator's name when there is one (``"operator 2"`` gives ``/hdtfusion/operator_2/alignment``,
    ``.../aligned_skeleton`` and ``.../aligned_markers``), else the topic's: ``/xsens2/skeleton``
    gives ``/hdtfusion/xsens2/...`` (the topic's words but its last one, for a topic of several).

    Parameters
    ----------
    moving_topic : str
        The suit's skeleton topic.
    operator : str, optional
        The operator's name (letters, digits and ``_`` kept, lower case; the rest ``_``).

    Returns
    -------
    tuple of str
        Its alignment, aligned skeleton and aligned markers topics.
    """
    parts = [p for p in moving_topic.split("/") if p]
    name = "_".join(parts[:-1] if len(parts) > 1 else parts) or "suit"
    if operator:
        from ..operators import operator_slug

        name = operator_slug(operator)
    return tuple(t.replace("/hdtfusion/", f"/hdtfusion/{name}/") for t in ALIGNMENT_TOPICS)  # type: ignore[return-value]


def _is_output(topic: str) -> bool:
    """Whether a topic is one an alignment writes (of one suit or of several)."""
    leaves = {t.rsplit("/", 1)[-1] for t in ALIGNMENT_TOPICS}
    return topic in ALIGNMENT_TOPICS or (topic.startswith("/hdtfusion/") and topic.rsplit("/", 1)[-1] in leaves)


_SYSTEM_NAMES = {"kinect": "Azure Kinect", "xsens": "Xsens MVN"}


@dataclass
class AlignSummary:
    """What :func:`align_recording` did."""

    reference_topic: str
    moving_topic: str
    steps: int = 0
    skipped: dict = field(default_factory=dict)
    final_transform: hf.Transform | None = None
    reference_root: str = ""
    moving_root: str = ""
    drift_translation_mm_s: float = math.nan
    drift_rotation_mrad_s: float = math.nan
    messages_written: int = 0
    counters: dict = field(default_factory=dict)
    drift: hf.DriftEstimate | None = None
    #: Median RMS residual of the aligned steps (m).
    residual_median_m: float = math.nan
    #: With several suits: every suit's own summary, by moving topic (this one is the first's).
    suits: dict = field(default_factory=dict)
    #: With several suits: the bodies no suit took (bystanders, and bodies refused at a step).
    bystanders: int = 0
    #: The operator whose suit this is (``operators:``, or the recording's own list), if named.
    operator: str = ""


@dataclass(frozen=True)
class _Plan:
    """What was checked about the source before the output is opened."""

    source: Path
    reference_topic: str
    moving_topic: str
    tree: hf.FrameTree
    total: int
    #: The earlier alignment's topics, dropped from the copy (``replace``), and its /tf pairs.
    replaced: tuple[str, ...]
    drop_tf: frozenset[tuple[str, str]]
    #: Every suit's topic (one, or the suits of a cell's operators).
    moving_topics: tuple[str, ...] = ()
    #: The operator of each suit's topic, where named.
    operators: tuple[tuple[str, str], ...] = ()
    #: Every camera's topic: the first, then each other one with its frame's static transform into
    #: the first one's frame (``(topic, frame, T_first_frame)``).
    cameras: tuple[tuple[str, str, hf.Transform], ...] = ()


def align_recording(
    source,
    output,
    config: hf.AlignerConfig | None = None,
    *,
    reference_topic: str | Sequence[str] | None = None,
    moving_topic: str | Sequence[str] | None = None,
    batch: bool = True,
    progress: bool = True,
    markers: bool = True,
    replace: bool = False,
    strict: bool = False,
    operators: Sequence[hf.Operator] | None = None,
    static_transforms: Sequence[tuple[str, str, hf.Transform]] = (),
) -> AlignSummary:
    """Align the two skeleton streams of ``source`` and write ``output``.

    ``output`` holds every message of ``source`` and adds ``/tf`` (reference root ← moving root,
    docs/conventions.md, at every aligned step), ``/hdtfusion/aligned_skeleton`` (each moving
    skeleton mapped into the reference root frame with the estimate in force),
    ``/hdtfusion/alignment`` (per-step diagnostics) and, with ``markers``,
    ``/hdtfusion/aligned_markers`` (MarkerArray). With ``batch`` (the default) the whole recording
    is aligned at once (:func:`hdtfusion.align_sequence`); ``batch=False`` feeds the streaming
    aligner frame by frame in recorded order, as a live session does: the steps are the same.

    A recording of a cell with several suits (several inertial skeleton topics, or several
    ``moving_topic``) aligns every suit to the one camera with :class:`hdtfusion.CellAligner`,
    streamed in recorded order (the bodies of each stamp shared out one to one,
    docs/operators.md): one ``/tf`` transform per suit (reference root <- that suit's root) and each
    suit's outputs under its name (:func:`suit_topics`). The summary is the first suit's, with
    every suit's in ``suits``. The suits are ``operators``' inertial topics when given (an
    ``operators:`` section, :func:`hdtfusion.read_operators`), else those the recording names
    (:func:`hdtfusion.adapters.mcap_io.read_operators`), else the topics as above; a named
    operator's outputs go under their name.

    Everything is checked before ``output`` is opened: ``source`` must be an MCAP file, the topics
    must carry skeletons of the configuration's reference and moving systems (swapped topics are
    refused, saying so), and a ``source`` that already holds an alignment (:data:`ALIGNMENT_TOPICS`)
    is refused unless ``replace``, which drops those topics and the earlier alignment's own ``/tf``
    transforms (reference root ← moving root) from the copy, so that estimates never stack; every
    other topic (a live session's indicators among them) is copied as it is. A recording in which
    no frame could be aligned raises :class:`~hdtfusion.adapters.mcap_io.RecordingError` after the
    fact. A chunk of ``source`` whose CRC does not match is skipped with a warning that names it,
    or, with ``strict``, raises that error.

    Parameters
    ----------
    source : str or os.PathLike
        The recording to align.
    output : str or os.PathLike
        The MCAP file to write.
    config : AlignerConfig, optional
        The aligner's configuration (the lab default).
    reference_topic : str or sequence of str, optional
        The markerless skeleton topic (guessed from the joints when not given), or several cameras'.
        Every camera after the first must be placed in the first one's frame by the recording's
        static transforms (``/tf_static``, for example from ``hdtfusion calibrate cameras``); its
        skeletons are mapped there and join the first camera's frames in recorded order, so that
        every camera's fits feed one estimate (aligned streaming). Each step's diagnostics name the
        frame of the camera it came from.
    moving_topic : str or sequence of str, optional
        The inertial skeleton topic, or every suit's (default: every inertial skeleton topic).
    batch : bool
        Align the whole recording at once (the default) rather than message by message.
    progress : bool
        Show progress lines.
    markers : bool
        Also write the aligned skeleton as MarkerArrays at 10 Hz.
    replace : bool
        Replace an existing output.
    strict : bool
        Stop at a damaged chunk instead of skipping it.
    operators : sequence of Operator, optional
        The cell's operators (their inertial topics are the suits; not with ``moving_topic``).
    static_transforms : sequence of (parent, child, Transform)
        Static transforms to add to the recording's ``/tf_static`` (a ``static_transforms:``
        list, :func:`hdtfusion.frames.read_static_transforms`; ``calibrate`` writes them).

    Returns
    -------
    AlignSummary
        What was aligned and skipped, the residuals and the drift.
    """
    from hdtfusion.adapters import mcap_io

    source, output = Path(source), Path(output)
    if source.resolve() == output.resolve():
        raise mcap_io.RecordingError("the output must be a different file from the source")
    config = config or hf.AlignerConfig()
    movings = [moving_topic] if isinstance(moving_topic, str) else None if moving_topic is None else list(moving_topic)
    if operators and movings:
        raise mcap_io.RecordingError("name the suits once: by operators or by moving topics, not both")
    named = tuple(operators or ()) if operators or movings else mcap_io.read_operators(source)
    if named:
        movings = [op.inertial for op in named]
    refs = [reference_topic] if isinstance(reference_topic, str) else reference_topic
    refs = None if refs is None else list(refs)
    plan = _plan(source, config, refs, movings, replace, static_transforms)
    if plan.cameras:
        batch = False  # the cameras' frames join in recorded order
    if named:
        plan = replaced(plan, operators=tuple((op.inertial, op.name) for op in named))
    with mcap_io.Recorder(output) as rec:
        if len(plan.moving_topics) > 1:
            cell = _CellJob(rec, plan, config, markers=markers)
            cell.copy_and_feed(strict=strict, progress=progress)
            cell.end()
            cell.summary.messages_written = rec.count
            return cell.finish()
        job = _AlignJob(rec, plan, config, markers=markers, batch=batch)
        job.summary.operator = dict(plan.operators).get(plan.moving_topic, "")
        job.copy_and_feed(strict=strict, progress=progress)
        if batch:
            job.align_window(final=True)
        else:
            job.push_bodies()
            job.aligner.flush()
            job.summary.counters = dict(job.aligner.counters)
        job.summary.messages_written = rec.count
    return job.finish()


def _plan(
    source: Path, config: hf.AlignerConfig, refs: list[str] | None, moving: list[str] | None, replace: bool,
    static: Sequence[tuple[str, str, hf.Transform]] = (),
) -> _Plan:  # fmt: skip
    """Check the source (topics, joint systems, cameras' places, an earlier alignment) before writing anything."""
    from hdtfusion.adapters import mcap_io

    ref_topic, movs = mcap_io.guess_cell_topics(source, refs[0] if refs else None, moving)
    refs = refs or [ref_topic]
    every = mcap_io.topics(source, time_ranges=False)
    _check_cameras(source, refs, {t.topic for t in every if t.understood == "skeleton"})
    first = mcap_io.first_skeletons(source, [*refs, *movs])  # one pass for every topic's first skeleton
    for mov_topic in movs:
        _check_roles(source, ref_topic, mov_topic, config, first)
    for cam in refs[1:]:
        _check_roles(source, cam, movs[0], config, first)
    tree = mcap_io.read_frame_tree(source)
    for parent, child, T in static:
        try:
            tree.set(parent, child, T)
        except hf.InputError as exc:
            raise hf.ConfigError(f"{parent} <- {child} does not fit the recording's /tf_static: {exc}",
                                 key="static_transforms") from None  # fmt: skip
    counts = {t.topic: t.count for t in every}
    earlier = tuple(sorted(t for t in counts if _is_output(t)))
    if earlier and not replace:
        raise mcap_io.RecordingError(
            f"{source} already holds an alignment ({', '.join(earlier)}); pass --force to replace it "
            "(every other topic is kept)"
        )
    drop_tf: set[tuple[str, str]] = set()  # with replace: (parent, child) of each /tf transform an earlier run wrote
    for mov_topic in movs if earlier and ref_topic in first else ():
        if mov_topic in first:
            ref_root, mov_root, _ = hf.root_transform(
                tree, hf.Transform.identity(), first[ref_topic].frame_id, first[mov_topic].frame_id
            )
            drop_tf.add((ref_root, mov_root))
    cameras = _cameras(source, refs, first, tree) if len(refs) > 1 else ()
    return _Plan(source, ref_topic, movs[0], tree, sum(counts.values()), earlier, frozenset(drop_tf), tuple(movs),
                 cameras=cameras)  # fmt: skip


def _check_cameras(source: Path, refs: list[str], held: set[str]) -> None:
    """Refuse a camera topic named twice or not a skeleton topic of the recording."""
    from hdtfusion.adapters import mcap_io

    if len(set(refs)) != len(refs):
        raise mcap_io.RecordingError(f"{source}: a reference topic is named twice: {refs}")
    missing = [t for t in refs[1:] if t not in held]
    if missing:
        raise mcap_io.RecordingError(
            f"{source}: no skeleton topic {missing[0]!r} for a camera; skeleton topics: {sorted(held)}"
        )


def _cameras(source: Path, refs: list[str], first: dict, tree: hf.FrameTree) -> tuple:
    """Return every camera's topic, frame and static transform into the first camera's frame; refuse one not placed."""
    from hdtfusion.adapters import mcap_io

    for t in refs:
        if t not in first:
            raise mcap_io.RecordingError(f"{source}: {t} holds no skeleton that can be decoded")
    base = first[refs[0]].frame_id
    out: list[tuple[str, str, hf.Transform]] = [(refs[0], base, hf.Transform.identity())]
    for t in refs[1:]:
        frame = first[t].frame_id
        if frame not in tree or base not in tree or tree.root(frame) != tree.root(base):
            raise mcap_io.RecordingError(
                f"{source}: no static transform places {t}'s frame {frame!r} in {base!r} (the first camera's); "
                f"calibrate the two (hdtfusion calibrate cameras {source} --reference {refs[0]} --moving {t}) and "
                "add its transform to /tf_static"
            )
        out.append((t, frame, tree.lookup(base, frame)))
    return tuple(out)


def _check_roles(path, ref_topic: str, mov_topic: str, config: hf.AlignerConfig, first: dict) -> None:
    """Refuse topics whose joints are not of the aligner's reference and moving systems."""
    from hdtfusion.adapters.mcap_io import RecordingError

    for topic, role, expected in ((ref_topic, "reference", config.reference), (mov_topic, "moving", config.moving)):
        if expected not in _SYSTEM_NAMES or topic not in first:
            continue  # a system hdtfusion does not know, or a topic with no decodable skeleton (checked later)
        found = system_of(first[topic])
        if found is not None and found != expected:
            hint = (
                "; the topics look swapped: exchange --reference-topic and --moving-topic"
                if {found, expected} == {"kinect", "xsens"}
                else ""
            )
            raise RecordingError(
                f"{path}: the {role} topic {topic} carries {_SYSTEM_NAMES[found]} joints, but the aligner's "
                f"{role} system is {expected} ({_SYSTEM_NAMES[expected]}){hint}"
            )


class _AlignJob:
    """One run of :func:`align_recording`: the recorder, the aligner and what they have produced."""

    def __init__(
        self, rec: Any, plan: _Plan, config: hf.AlignerConfig, *, markers: bool, batch: bool,
        outputs: tuple[str, str, str] = ALIGNMENT_TOPICS,
    ) -> None:  # fmt: skip
        self.rec, self.plan, self.config = rec, plan, config
        self.markers, self.batch = markers, batch
        #: Where the steps, the aligned skeleton and its markers go.
        self.outputs = outputs
        self.summary = AlignSummary(plan.reference_topic, plan.moving_topic)
        self.skipped: Counter = Counter()
        self.residuals: list[float] = []
        self.stamps: list[float] = []
        self.translations: list[np.ndarray] = []
        self.rotations: list[np.ndarray] = []
        self.ref_frame = self.mov_frame = ""
        #: The estimate in force in the root frames, and those frames (reference root, moving root).
        self.T_root: hf.Transform | None = None
        self.roots: tuple[str, str] = ("", "")
        self._root_parts: dict[tuple[str, str], tuple] = {}
        self._to_root: dict[str, hf.Transform | None] = {}
        self._last_marker: int | None = None
        # the batch path's windows: the frames not yet aligned or written, and what carries over
        self.state = hf.SequenceState(config) if batch and config.pairing != "latest" else None
        self.pending: dict[bool, list] = {True: [], False: []}  # reference?: SkeletonSeries pieces
        #: The streaming path's reference bodies of the latest stamp, not yet given to the aligner.
        self.bodies: list[hf.Skeleton] = []
        self.moving_high = -math.inf  # the latest moving stamp kept (a later one must be after it)
        self.written_until = -math.inf  # the latest moving stamp whose aligned skeleton is written
        self.carry: tuple[np.ndarray, np.ndarray] | None = None  # the estimate at the last step so far
        self.last_decisecond = math.nan  # of the last marker array written (10 Hz)
        self.seen = {True: 0, False: 0}  # frames of each stream
        self.taken = 0  # skeleton messages read
        self.aligner = hf.SkeletonAligner(config, on_step=self.on_step)
        #: The other cameras' topics: the first camera's frame and the static transform into it.
        self._into = {t: (plan.cameras[0][1], T) for t, _, T in plan.cameras[1:]}
        #: The camera frame of the recent frame sets that came from another camera (by stamp).
        self.set_camera: dict[float, str] = {}

    # --- reading ------------------------------------------------------------------------------------
    def copy_and_feed(self, *, strict: bool, progress: bool) -> None:
        """Copy every message and hand the two skeleton streams on, in one pass.

        One pass over the source: copy every message (a block at a time: one hold of the recorder's
        lock), and hand the two skeleton streams on in the order they were recorded (the order a live
        aligner would have seen). What was read is in the output even when the pass is interrupted.
        """
        from hdtfusion.adapters import mcap_io
        from hdtfusion.adapters.mcap_io.reader import Decoders
        from hdtfusion.adapters.mcap_io.series import SeriesBuilder

        plan = self.plan
        cams = tuple(c[0] for c in plan.cameras) or (plan.reference_topic,)
        wanted = (*cams, *(plan.moving_topics or (plan.moving_topic,)))
        self.builders = {t: SeriesBuilder(t) for t in wanted} if self.batch else {}
        self.decoders = Decoders()
        copies: list = []
        with Progress(plan.total, "copying and aligning", enabled=progress) as bar:
            try:
                for k, item in enumerate(mcap_io.iter_raw(plan.source, strict=strict)):
                    schema, ch, msg = item
                    if plan.replaced and (
                        ch.topic in plan.replaced or (ch.topic == "/tf" and _ours_tf(msg, plan.drop_tf))
                    ):
                        continue  # replaced by this run's outputs
                    copies.append(item)
                    if k % 5000 == 0:
                        self.rec.copy_many(copies)
                        copies.clear()
                        bar.update(5000)
                    if ch.topic in wanted:
                        self.feed(schema, ch, msg)
            finally:
                self.rec.copy_many(copies)

    def feed(self, schema: Any, ch: Any, msg: Any) -> None:
        """Hand one skeleton message on: to its topic's columns (batch) or decoded to the aligner."""
        from hdtfusion.adapters.mcap_io.reader import skeletons_from

        t, codec = self.decoders.get(schema)
        if self.batch:  # columns: decoded together, aligned a window at a time
            self.builders[ch.topic].add(t, codec, bytes(msg.data), msg.log_time, system=self.decoders.system(ch))
            self.taken += 1
            if self.taken % self.WINDOW_MESSAGES == 0:
                self.align_window(final=False)
            return
        try:
            skels = skeletons_from(t, codec, msg.data, system=self.decoders.system(ch))
        except (hf.ProtocolError, hf.InputError) as exc:
            self.skipped["undecodable message"] += 1
            log.warning("%s: skipped a message at log time %d: %s", ch.topic, msg.log_time, exc)
            return
        camera = self._into.get(ch.topic)
        for skel in skels:
            if camera is not None:  # another camera's body, in the first camera's frame
                self.set_camera[skel.stamp] = skel.frame_id
                skel = skel.transformed(camera[1], camera[0])
            self.take(skel, reference=camera is not None or ch.topic == self.plan.reference_topic, topic=ch.topic)

    def take(self, skel: hf.Skeleton, *, reference: bool, topic: str = "") -> None:
        """Take a decoded skeleton (of ``topic``) to the streaming aligner.

        The reference bodies of one stamp (one message's, or consecutive messages') go to the
        aligner together, as one frame set: when a reference skeleton of another stamp or a
        moving skeleton comes, or at the end.
        """
        if reference:
            for job in self._jobs():
                job.ref_frame = skel.frame_id
            if self.bodies and self.bodies[0].stamp != skel.stamp:
                self.push_bodies()
            self.bodies.append(skel)
            return
        self.push_bodies()
        job = self._job(topic)
        job.mov_frame = skel.frame_id
        self._push_moving(topic, skel)
        if job.T_root is not None:
            job.write_aligned(skel)

    def push_bodies(self) -> None:
        """Give the held reference bodies (one stamp's) to the streaming aligner as one frame set."""
        if self.bodies:
            bodies, self.bodies = self.bodies, []
            self._push_reference(bodies)
            if len(self.set_camera) > 4096:  # the steps of older sets are written: keep the recent ones
                for stamp in list(self.set_camera)[:2048]:
                    del self.set_camera[stamp]

    # the streaming path's aligner: one suit's here, a cell's in _CellJob
    def _jobs(self) -> tuple[_AlignJob, ...]:
        return (self,)

    def _job(self, topic: str) -> _AlignJob:
        return self

    def _push_moving(self, topic: str, skel: hf.Skeleton) -> None:
        self.aligner.push_moving(skel)

    def _push_reference(self, bodies: list[hf.Skeleton]) -> None:
        self.aligner.push_reference(bodies)

    #: Skeleton messages read between two windows of the batch path (the memory of a window, not
    #: of the recording: the arrays of about this many frames, whatever the recording's length).
    WINDOW_MESSAGES = 20_000

    def align_window(self, *, final: bool) -> None:
        """Align the reference frames whose moving neighbours have all come, and write their outputs.

        The batch path, one window at a time: :func:`hdtfusion.align_sequence` with a
        :class:`~hdtfusion.SequenceState` over the reference frames read so far whose stamp the
        moving stream has reached (all of them at the end), then their steps, ``/tf``, and the
        aligned skeleton of every moving frame whose estimate is now known. What a later frame
        may still need stays: the moving frames within ``max_skew`` of the next reference frame.
        The steps are those of the whole recording at once (``SequenceState``) when each stream's
        stamps increase in file order; a reference frame older than one of an earlier window is
        skipped as out of order, as the streaming aligner skips it. ``pairing="latest"`` pairs by
        arrival and is aligned whole, at the end.
        """
        from hdtfusion.adapters.mcap_io.series import join_series

        self._take_pieces()
        if final:
            self._check_streams()
        elif self.state is None or not self.pending[True] or not self.pending[False]:
            return
        ref, mov = (join_series(self.pending[k]) for k in (True, False))
        if final:
            n = len(ref)
        else:
            n = int(np.searchsorted(ref.stamps, mov.stamps[-1], side="right")) if len(mov) else 0
            if n == len(ref) and n:  # the latest stamp's bodies may go on in the next messages: wait
                n = int(np.searchsorted(ref.stamps, ref.stamps[-1], side="left"))
        if n == 0 and not final:
            self.pending = {True: [ref], False: [mov]}
            return
        res = self._align(ref.rows(0, n), mov) if n else None
        if res is not None:
            self.write_steps(res)
        # a moving frame's estimate is known once every reference frame up to its stamp is aligned
        if n < len(ref):
            done = int(np.searchsorted(mov.stamps, ref.stamps[n], side="left"))
        else:
            done = len(mov) if final else int(np.searchsorted(mov.stamps, ref.stamps[n - 1], side="right"))
        new = int(np.searchsorted(mov.stamps, self.written_until, side="right"))
        if done > new:
            self.write_aligned_series(mov.rows(new, done), res)
            self.written_until = float(mov.stamps[done - 1])
        if final:
            return
        if res is not None and len(res):
            self.carry = (res.rotation[-1], res.translation[-1])
        needed = int(np.searchsorted(mov.stamps, float(ref.stamps[n - 1]) - self.config.max_skew, side="left"))
        self.pending = {True: [ref.rows(n)], False: [mov.rows(min(needed, done))]}

    def _take_pieces(self) -> None:
        """Move what the two builders have decoded to the pending pieces (moving frames that increase)."""
        from hdtfusion.pairing import increasing

        for reference, topic in ((True, self.plan.reference_topic), (False, self.plan.moving_topic)):
            got = self.builders[topic].take()
            if got is None or not len(got):
                continue
            self.seen[reference] += len(got)
            name = "ref_frame" if reference else "mov_frame"
            setattr(self, name, getattr(self, name) or got.frame_id)
            if not reference and self.state is not None:  # the rule align_sequence applies, across windows
                keep = increasing(got.stamps, self.moving_high)
                if not keep.all():
                    got = type(got)(got.stamps[keep], got.ids, got.positions[keep], got.confidence[keep],
                                    got.frame_id, got.system)  # fmt: skip
                if not len(got):
                    continue
                self.moving_high = float(got.stamps[-1])
            self.pending[reference].append(got)

    def _check_streams(self) -> None:
        """Count the undecodable messages and refuse a recording with an empty skeleton stream."""
        from hdtfusion.adapters.mcap_io import RecordingError

        for b in self.builders.values():
            b.close()
            if b.skipped:
                self.skipped["undecodable message"] += b.skipped
        if not self.seen[True] or not self.seen[False]:
            raise RecordingError("one of the skeleton streams is empty")

    def _align(self, ref: Any, mov: Any) -> Any:
        """:func:`hdtfusion.align_sequence` over one window (the state carries the buffer across)."""
        return hf.align_sequence(ref, mov, self.config, state=self.state)

    def write_steps(self, res: Any) -> None:
        """Write every step's diagnostics and, where aligned, its estimate.

        Every step's diagnostics on ``/hdtfusion/alignment`` and, where aligned, its estimate in the
        root frames on ``/tf``: as :meth:`on_step` writes them, from the result's arrays.
        """
        from hdtfusion.adapters.mcap_io import messages as M
        from hdtfusion.rotations import quat_xyzw_from_matrix

        from ..fit import SKIP_REASONS

        S = len(res)
        self.summary.steps += S
        codes = res.skip_code
        for c, n in zip(*np.unique(codes[codes >= 0], return_counts=True)):
            self.skipped[SKIP_REASONS[int(c)]] += int(n)
        ok = codes < 0
        self.residuals.extend(res.rms[ok & np.isfinite(res.rms)].tolist())

        def tq(R: np.ndarray, t: np.ndarray) -> np.ndarray:  # (S, 7): translation, quaternion; NaN when absent
            out = np.full((S, 7), np.nan)
            have = ~np.isnan(t[:, 0])
            out[have, :3] = t[have]
            out[have, 3:] = quat_xyzw_from_matrix(R[have])
            return out

        frame_tq, est_tq = tq(res.frame_rotation, res.frame_translation), tq(res.rotation, res.translation)
        step_type, tf_type = M.ROS_NAMES["AlignmentStep"], M.ROS_NAMES["TFMessage"]
        reasons = [None if c < 0 else SKIP_REASONS[c] for c in codes.tolist()]
        datas = M.encode_alignment_steps(
            res.stamps, self.ref_frame, reasons, res.rms, res.n_rotation_pairs, res.n_clusters, res.flipped,
            res.skew, frame_tq, est_tq,
        )  # fmt: skip
        self.rec.write_many(self.outputs[0], step_type, datas, res.stamps.tolist())
        have = ~np.isnan(res.translation[:, 0])
        if not have.any():
            return
        ref_root, mov_root, R_root, t_root = self.roots_of(res.rotation[have], res.translation[have])
        q_root = quat_xyzw_from_matrix(R_root)
        self.T_root = hf.Transform(R_root[-1], t_root[-1], check=False)  # the last estimate, as on_step keeps it
        self.roots = (ref_root, mov_root)
        aligned = ok[have]
        stamps = res.stamps[have][aligned]
        values = np.concatenate([t_root[aligned], q_root[aligned]], axis=1)[:, None, :]
        tfs = M.encode_tf_messages(stamps, ((ref_root, mov_root),), values)
        self.rec.write_many("/tf", tf_type, tfs, stamps.tolist())
        self.stamps.extend(stamps.tolist())
        self.translations.extend(t_root[aligned])
        self.rotations.extend(R_root[aligned])

    def roots_of(self, R: np.ndarray, t: np.ndarray) -> tuple[str, str, np.ndarray, np.ndarray]:
        """:meth:`root_of` for arrays of estimates ``(K, 3, 3)``, ``(K, 3)``.

        ``A T B`` composed as :class:`~hdtfusion.Transform` composes (rotation ``A_R T_R``, then ``B``).
        """
        ref_root, mov_root, A, B = self.root_parts()
        if A is not None:
            R, t = A.rotation @ R, t @ A.rotation.T + A.translation
        if B is not None:
            R, t = R @ B.rotation, np.einsum("kij,j->ki", R, B.translation) + t
        return ref_root, mov_root, R, t

    #: Moving frames mapped and written together (bounds the memory of the aligned skeleton's arrays).
    BLOCK = 4096

    def write_aligned_series(self, mov: Any, res: Any | None) -> None:
        """Write each moving frame in the reference root frame, a block at a time.

        Each moving frame in the reference root frame with the estimate in force at its stamp
        (``/hdtfusion/aligned_skeleton``; markers at 10 Hz), computed :attr:`BLOCK` frames at a time:
        the window's steps, or before its first step the estimate the previous window ended with.
        """
        from hdtfusion.adapters.mcap_io import COLORS

        if res is not None:
            R_in, t_in = res.transform_at(mov.stamps)
        else:
            R_in, t_in = np.full((len(mov), 3, 3), np.nan), np.full((len(mov), 3), np.nan)
        if self.carry is not None:
            early = mov.stamps < (res.stamps[0] if res is not None and len(res) else math.inf)
            R_in[early], t_in[early] = self.carry
        frames = np.flatnonzero(~np.isnan(t_in[:, 0]))
        T_mm = self.skeleton_to_root(mov.frame_id)
        last = self.last_decisecond  # of the last marker written (10 Hz is enough to look at)
        for b in range(0, frames.size, self.BLOCK):
            k = frames[b : b + self.BLOCK]
            ref_root, _, R, t = self.roots_of(R_in[k], t_in[k])
            if T_mm is not None:
                R, t = R @ T_mm.rotation, np.einsum("kij,j->ki", R, T_mm.translation) + t
            P = mov.positions[k]
            aligned = P @ R.transpose(0, 2, 1) + t[:, None, :]  # p R^T + t, as Transform.apply maps points
            stamps, conf = mov.stamps[k], mov.confidence[k]
            aligned[~np.isfinite(P).all(axis=2)] = np.nan  # a joint the frame lacks stays out
            self.rec.write_skeletons(self.outputs[1], stamps, ref_root, mov.ids, aligned, conf, system=mov.system)
            if not self.markers:
                continue
            deciseconds = np.round(stamps * 10)
            new = np.flatnonzero(deciseconds != np.r_[last, deciseconds[:-1]])
            last = self.last_decisecond = deciseconds[-1]
            if new.size:
                self.rec.write_skeletons_markers(
                    self.outputs[2], stamps[new], ref_root, mov.ids, aligned[new], XSENS_BONES,
                    ns="aligned", color=COLORS["aligned"],
                )  # fmt: skip

    # --- writing ------------------------------------------------------------------------------------
    def on_step(self, step: hf.AlignmentStep) -> None:
        """Count a step and write its diagnostics and, when fitted, its transform on ``/tf``."""
        self.summary.steps += 1
        if step.skipped:
            self.skipped[step.skipped] += 1
        elif math.isfinite(step.rms):
            self.residuals.append(step.rms)
        self.rec.write_alignment_step(self.outputs[0], step, self.set_camera.get(step.stamp, self.ref_frame))
        if step.transform is None:
            return
        ref_root, mov_root, T_root = self.root_of(step.transform)
        self.T_root, self.roots = T_root, (ref_root, mov_root)
        if step.skipped is None:
            self.rec.write_transforms([(ref_root, mov_root, T_root)], step.stamp)
            self.stamps.append(step.stamp)
            self.translations.append(T_root.translation)
            self.rotations.append(T_root.rotation)

    def root_parts(self) -> tuple[str, str, hf.Transform | None, hf.Transform | None]:
        """Return the parts of the root transform for the skeletons' frames.

        ``(reference root, moving root, A, B)`` with ``T_root = A T B`` for the skeletons' frames.

        ``A`` the reference frame in its root, ``B`` the moving root in the moving frame (None for
        identity), from the recording's static calibrations, cached per pair of frames.
        """
        key = (self.ref_frame, self.mov_frame)
        hit = self._root_parts.get(key)
        if hit is None:
            tree = self.plan.tree
            ref_root, mov_root, _ = hf.root_transform(tree, hf.Transform.identity(), *key)
            A = tree.lookup(ref_root, key[0]) if key[0] in tree else None
            B = tree.lookup(mov_root, key[1]).inverse() if key[1] in tree else None
            hit = self._root_parts[key] = (ref_root, mov_root, A, B)
        return hit

    def root_of(self, step_T: hf.Transform) -> tuple[str, str, hf.Transform]:
        """Return a step's estimate between the two roots.

        A step's ``reference frame <- moving frame`` estimate as ``reference root <- moving root``
        through the recording's static calibrations (:meth:`root_parts`).
        """
        ref_root, mov_root, A, B = self.root_parts()
        T = step_T if A is None else A @ step_T
        return ref_root, mov_root, (T if B is None else T @ B)

    def skeleton_to_root(self, frame: str) -> hf.Transform | None:
        """Return a moving skeleton's frame in its tree's root (None when it is the root, or in no tree)."""
        if frame not in self._to_root:
            tree = self.plan.tree
            T_mm = tree.lookup(tree.root(frame), frame) if frame in tree else None
            self._to_root[frame] = None if T_mm is None or T_mm.allclose(hf.Transform.identity(), atol=0.0) else T_mm
        return self._to_root[frame]

    def write_aligned(self, moving: hf.Skeleton) -> None:
        """Write the moving skeleton in the reference root frame (streaming).

        The estimate in force maps it.
        """
        assert self.T_root is not None  # (called once an estimate exists)
        T_root, ref_root = self.T_root, self.roots[0]
        # T_root maps the moving root frame into the reference root; the skeleton is in its own frame.
        T_mm = self.skeleton_to_root(moving.frame_id)
        aligned = moving.transformed(T_root if T_mm is None else T_root @ T_mm, ref_root)
        self.rec.write_skeleton(self.outputs[1], aligned)
        decisecond = round(moving.stamp * 10)
        if self.markers and decisecond != self._last_marker:
            from hdtfusion.adapters.mcap_io import COLORS

            self._last_marker = decisecond  # 10 Hz is enough to look at
            color = COLORS["aligned"]
            self.rec.write_skeleton_markers(self.outputs[2], aligned, XSENS_BONES, ns="aligned", color=color)

    def finish(self) -> AlignSummary:
        """Return the summary, with the drift of the estimates; refuses a run that aligned no frame."""
        from hdtfusion.adapters.mcap_io import RecordingError

        s, plan = self.summary, self.plan
        s.skipped = dict(self.skipped)
        s.residual_median_m = float(np.median(self.residuals)) if self.residuals else math.nan
        if not self.stamps:
            reasons = ", ".join(f"{n:,} {r}" for r, n in sorted(self.skipped.items(), key=lambda kv: -kv[1]))
            raise RecordingError(
                f"no frame of {plan.source} could be aligned ({s.steps:,} steps of {plan.reference_topic} against "
                f"{plan.moving_topic}, skipped: {reasons}); check the topics and the configuration"
            )
        if self.T_root is not None:
            s.final_transform = self.T_root
            s.reference_root, s.moving_root = self.roots
        s.drift = hf.estimate_drift(np.asarray(self.stamps), np.asarray(self.rotations), np.asarray(self.translations))
        s.drift_translation_mm_s = s.drift.translation_mm_s
        s.drift_rotation_mrad_s = s.drift.rotation_mrad_s
        return s


def _ours_tf(msg, pairs: frozenset[tuple[str, str]]) -> bool:
    """Whether a ``/tf`` message holds only transforms ``(parent, child)`` that an earlier alignment wrote."""
    from hdtfusion.adapters.mcap_io import messages

    if not pairs:
        return False
    try:
        frames = messages.tf_frames(msg.data)
    except hf.ProtocolError:
        return False  # not ours to judge: copied as it is
    return bool(frames) and all(f in pairs for f in frames)


class _CellJob(_AlignJob):
    """One run of :func:`align_recording` on a cell of several suits: one :class:`_AlignJob` per suit.

    The copy pass is this job's; the reference bodies of each stamp and every suit's skeletons go
    to one :class:`hdtfusion.CellAligner` in recorded order, and each suit's steps to that suit's
    job, which writes its ``/tf`` transform and its outputs (:func:`suit_topics`).
    """

    def __init__(self, rec: Any, plan: _Plan, config: hf.AlignerConfig, *, markers: bool) -> None:
        super().__init__(rec, plan, config, markers=markers, batch=False)
        who = dict(plan.operators)
        self.suits = {
            t: _AlignJob(rec, replaced(plan, moving_topic=t, moving_topics=(t,)), config, markers=markers,
                         batch=False, outputs=suit_topics(t, who.get(t)))
            for t in plan.moving_topics
        }  # fmt: skip
        for t, job in self.suits.items():
            job.summary.operator = who.get(t, "")
            job.set_camera = self.set_camera  # the cell reads the cameras; each suit's steps name theirs
        self.cell = hf.CellAligner(list(self.suits), config, on_step=lambda t, step: self.suits[t].on_step(step))

    def _jobs(self) -> tuple[_AlignJob, ...]:
        return tuple(self.suits.values())

    def _job(self, topic: str) -> _AlignJob:
        return self.suits[topic]

    def _push_moving(self, topic: str, skel: hf.Skeleton) -> None:
        self.cell.push_moving(topic, skel)

    def _push_reference(self, bodies: list[hf.Skeleton]) -> None:
        self.cell.push_reference(bodies)

    def end(self) -> None:
        """Resolve what is pending at the end of the recording."""
        self.push_bodies()
        self.cell.flush()

    def finish(self) -> AlignSummary:
        """Return the first suit's summary, with every suit's (each refuses a suit that aligned no frame)."""
        summaries = {}
        for topic, job in self.suits.items():
            job.skipped.update(self.skipped)  # undecodable messages: the cell's, counted for each suit
            job.summary.counters = dict(self.cell.aligners[topic].counters)
            summaries[topic] = job.finish()
        first = summaries[self.plan.moving_topics[0]]
        first.suits, first.bystanders = summaries, self.cell.bystanders
        first.messages_written = self.summary.messages_written
        return first
