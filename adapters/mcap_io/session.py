"""Whole-recording jobs: write a simulated session, align a recording into a new one."""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.joints import KINECT_BONES, XSENS_BONES, joint_system
from hdtfusion.progress import Progress

from . import messages as M
from .reader import Decoders, RecordingError, iter_raw, read_frame_tree, skeletons_from, topics
from .recorder import COLORS, Recorder

log = logging.getLogger(__name__)

#: Topics hdtfusion writes; never taken as input skeleton streams.
OUTPUT_PREFIX = "/hdtfusion/"


#: Where a simulated session's physiological streams are written.
PHYSIOLOGY_TOPICS = {"ecg": "/polar_h10/ecg", "rr": "/polar_h10/rr", "ch1_eda": "/plux/ch1_eda"}


def write_session(path, session, result=None, *, progress: bool = True, markers: bool = True) -> int:
    """Write a simulated :class:`hdtfusion.app.sim.SimulatedSession` as a ROS 2 recording.

    Topics: ``/markerless/skeleton`` (StampedSkeleton in ``depth_camera_link``), ``/xsens/skeleton``
    (in ``xsens``), ``/tf_static`` (``world`` ← ``depth_camera_link``), and with ``markers``
    ``/markerless/markers`` (MarkerArray at 10 Hz for a quick look in Foxglove), and the worker's
    physiology as the devices' adapters record it (``/polar_h10/ecg``, ``/polar_h10/rr``,
    ``/plux/ch1_eda``). Returns the number of messages written.
    """
    total = int(session.markerless_has_body.sum()) + session.inertial_stamps.size
    with Recorder(path) as rec, Progress(total, f"writing {path}", enabled=progress) as bar:
        t0 = float(min(session.markerless_stamps[0], session.inertial_stamps[0]))
        rec.write_transforms([("world", "depth_camera_link", session.T_world_camera)], t0, static=True)
        n_ref = 0
        for k, (_, is_reference, s) in enumerate(session.events()):
            if is_reference:
                rec.write_skeleton("/markerless/skeleton", s)
                n_ref += 1
                if markers and n_ref % 3 == 1:  # 10 Hz
                    rec.write_skeleton_markers(
                        "/markerless/markers", s, KINECT_BONES, ns="markerless", color=COLORS["markerless"]
                    )
            else:
                rec.write_skeleton("/xsens/skeleton", s)
            if k % 5000 == 0:
                bar.update(5000)
        physiology = getattr(session, "physiology", None)
        if physiology is not None:
            for _, stream, fields in physiology.chunks(session.config.start_time):
                rec.write_signal(PHYSIOLOGY_TOPICS[stream], **fields)
        return rec.count


def guess_skeleton_topics(path, reference: str | None = None, moving: str | None = None) -> tuple[str, str]:
    """The reference (markerless) and moving (inertial) skeleton topics of a recording.

    Given topics are checked; missing ones are guessed from the joints of the first skeleton
    (Azure Kinect ids 0-31 vs Xsens MVN 1-23). Raises :class:`RecordingError` listing the
    candidates when the guess is ambiguous.
    """
    infos = [
        t
        for t in topics(path, time_ranges=False)
        if t.understood == "skeleton" and not t.topic.startswith(OUTPUT_PREFIX) and t.count > 0
    ]
    names = [t.topic for t in infos]
    for given, role in ((reference, "reference"), (moving, "moving")):
        if given is not None and given not in names:
            raise RecordingError(f"{path}: no skeleton topic {given!r} for the {role} stream; skeleton topics: {names}")
    if reference and moving:
        return reference, moving
    kinds: dict[str, list[str]] = {"kinect": [], "xsens": []}
    # Prefer skeleton messages over visualization markers of the same body.
    typed = {t.topic: t.type for t in infos}
    if any("MarkerArray" not in typed[t] for t in names):
        names = [t for t in names if "MarkerArray" not in typed[t] or t in (reference, moving)]
    todo = [t for t in names if t not in (reference, moving)]
    first = _first_skeletons(path, todo)
    for t in todo:
        kind = joint_system(first[t].ids.tolist()) if t in first else None
        if kind:
            kinds[kind].append(t)
    ref = reference or (kinds["kinect"][0] if len(kinds["kinect"]) == 1 else None)
    mov = moving or (kinds["xsens"][0] if len(kinds["xsens"]) == 1 else None)
    if ref is None or mov is None:
        raise RecordingError(
            f"{path}: cannot tell which skeleton topics to align (markerless candidates {kinds['kinect']}, "
            f"inertial candidates {kinds['xsens']}); pass --reference-topic and --moving-topic"
        )
    return ref, mov


def _first_skeletons(path, wanted: list[str]) -> dict[str, hf.Skeleton]:
    """The first decodable skeleton of each topic in ``wanted`` (one pass, stopping when all are seen)."""
    decoders = Decoders()
    first: dict[str, hf.Skeleton] = {}
    if not wanted:
        return first
    for schema, ch, msg in iter_raw(path, wanted):
        if ch.topic in first:
            continue
        t, codec = decoders.get(schema)
        try:
            skels = skeletons_from(t, codec, msg.data)
        except (hf.ProtocolError, hf.InputError):
            continue
        if skels:
            first[ch.topic] = skels[0]
        if len(first) == len(wanted):
            break
    return first


_SYSTEM_NAMES = {"kinect": "Azure Kinect", "xsens": "Xsens MVN"}


def _check_roles(path, ref_topic: str, mov_topic: str, config: hf.AlignerConfig, first: dict) -> None:
    """Refuse topics whose joints are not of the aligner's reference and moving systems."""
    for topic, role, expected in ((ref_topic, "reference", config.reference), (mov_topic, "moving", config.moving)):
        if expected not in _SYSTEM_NAMES or topic not in first:
            continue  # a system hdtfusion does not know, or a topic with no decodable skeleton (checked later)
        found = joint_system(first[topic].ids.tolist())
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


def recover(source, output, *, progress: bool = True) -> int:
    """Rewrite a recording that was not closed (killed, or cut short) as a whole MCAP file.

    Every message ``source`` still holds (up to its last complete record, chunks with a bad CRC
    skipped with a warning) is copied with its schema, channel and times into ``output``, which
    gets a summary, indexes and a footer, so every MCAP tool opens it. Its metadata says it was
    recovered (``ended``: ``"recovered from <name>: <n> messages"``). Returns the number of
    messages.
    """
    source, output = Path(source), Path(output)
    if source.resolve() == output.resolve():
        raise RecordingError("the output must be a different file from the recording")
    n = 0
    with Recorder(output) as rec:
        with Progress(max(source.stat().st_size, 1), f"recovering {source.name}", enabled=progress) as bar:
            for schema, ch, msg in iter_raw(source, warn=False):
                rec.copy(schema, ch, msg)
                n += 1
                if n % 5000 == 0:
                    bar.update(5000 * max(len(msg.data), 1))
        rec.close(ended=f"recovered from {source.name}: {n} messages")
    return n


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


def align_recording(
    source,
    output,
    config: hf.AlignerConfig | None = None,
    *,
    reference_topic: str | None = None,
    moving_topic: str | None = None,
    batch: bool = False,
    progress: bool = True,
    markers: bool = True,
    replace: bool = False,
    strict: bool = False,
) -> AlignSummary:
    """Align the two skeleton streams of ``source`` and write ``output``.

    ``output`` holds every message of ``source`` and adds ``/tf`` (reference root ← moving root,
    docs/conventions.md, at every aligned step), ``/hdtfusion/aligned_skeleton`` (each moving skeleton mapped
    into the reference root frame with the estimate in force), ``/hdtfusion/alignment``
    (per-step diagnostics) and, with ``markers``, ``/hdtfusion/aligned_markers`` (MarkerArray).

    Everything is checked before ``output`` is opened: ``source`` must be an MCAP file, the topics
    must carry skeletons of the configuration's reference and moving systems (swapped topics are
    refused, saying so), and a ``source`` that already holds hdtfusion's outputs (``/hdtfusion/…``
    topics) is refused unless ``replace``, which drops those topics and hdtfusion's own
    ``/tf`` transforms (reference root ← moving root) from the copy, so that estimates never stack.
    A recording in which no frame could be aligned raises :class:`RecordingError` after the fact.
    A chunk of ``source`` whose CRC does not match is skipped with a warning that names it, or, with
    ``strict``, raises :class:`RecordingError`.
    """
    source, output = Path(source), Path(output)
    if source.resolve() == output.resolve():
        raise RecordingError("the output must be a different file from the source")
    config = config or hf.AlignerConfig()
    ref_topic, mov_topic = guess_skeleton_topics(source, reference_topic, moving_topic)
    first = _first_skeletons(source, [ref_topic, mov_topic])
    _check_roles(source, ref_topic, mov_topic, config, first)
    tree = read_frame_tree(source)
    counts = {t.topic: t.count for t in topics(source, time_ranges=False)}
    ours = sorted(t for t in counts if t.startswith(OUTPUT_PREFIX))
    if ours and not replace:
        raise RecordingError(
            f"{source} already holds hdtfusion's alignment outputs ({', '.join(ours)}); "
            "pass --force (replace=True) to replace them"
        )
    drop_tf = None  # with replace: the (parent, child) of the /tf transform an earlier run wrote
    if ours and ref_topic in first and mov_topic in first:
        ref_root, mov_root, _ = hf.root_transform(
            tree, hf.Transform.identity(), first[ref_topic].frame_id, first[mov_topic].frame_id
        )
        drop_tf = (ref_root, mov_root)
    summary = AlignSummary(ref_topic, mov_topic)
    total = sum(counts.values())
    stamps, translations, rotations = [], [], []
    with Recorder(output) as rec:
        state: dict[str, Any] = {"T": None, "ref_frame": None, "mov_frame": None}

        roots: dict = {}  # (reference frame, moving frame) -> the static parts of the root transform

        def root_of(step_T: hf.Transform):
            key = (state["ref_frame"], state["mov_frame"])
            hit = roots.get(key)
            if hit is None:
                ref_root, mov_root, _ = hf.root_transform(tree, hf.Transform.identity(), *key)
                A = tree.lookup(ref_root, key[0]) if key[0] in tree else None
                B = tree.lookup(mov_root, key[1]).inverse() if key[1] in tree else None
                hit = roots[key] = (ref_root, mov_root, A, B)
            ref_root, mov_root, A, B = hit
            T = step_T if A is None else A @ step_T
            return ref_root, mov_root, (T if B is None else T @ B)

        def publish(step: hf.AlignmentStep) -> None:
            rec.write_alignment_step("/hdtfusion/alignment", step, state["ref_frame"] or "")
            if step.transform is None:
                return
            ref_root, mov_root, T_root = root_of(step.transform)
            state["T"], state["roots"] = T_root, (ref_root, mov_root)
            if step.skipped is None:
                rec.write_transforms([(ref_root, mov_root, T_root)], step.stamp)
                stamps.append(step.stamp)
                translations.append(T_root.translation)
                rotations.append(T_root.rotation)

        skipped: Counter = Counter()

        residuals: list[float] = []

        def on_step(step):
            summary.steps += 1
            if step.skipped:
                skipped[step.skipped] += 1
            elif math.isfinite(step.rms):
                residuals.append(step.rms)
            publish(step)

        aligner = hf.SkeletonAligner(config, on_step=on_step)
        decoders = Decoders()
        ref_list, mov_list = [], []
        # One pass over the source: copy every message, and feed the two skeleton streams to the
        # aligner in the order they were recorded (the order a live aligner would have seen).
        with Progress(total, "copying and aligning" if not batch else "copying and reading", enabled=progress) as bar:
            for k, (schema, ch, msg) in enumerate(iter_raw(source, strict=strict)):
                if ours and (ch.topic.startswith(OUTPUT_PREFIX) or (ch.topic == "/tf" and _ours_tf(msg, drop_tf))):
                    continue  # replaced by this run's outputs
                rec.copy(schema, ch, msg)
                if k % 5000 == 0:
                    bar.update(5000)
                if ch.topic != ref_topic and ch.topic != mov_topic:
                    continue
                t, codec = decoders.get(schema)
                try:
                    skels = skeletons_from(t, codec, msg.data)
                except (hf.ProtocolError, hf.InputError) as exc:
                    skipped["undecodable message"] += 1
                    log.warning("%s: skipped a message at log time %d: %s", ch.topic, msg.log_time, exc)
                    continue
                for skel in skels:
                    if ch.topic == ref_topic:
                        state["ref_frame"] = skel.frame_id
                        if batch:
                            ref_list.append(skel)
                        else:
                            aligner.push_reference(skel)
                    else:
                        state["mov_frame"] = skel.frame_id
                        if batch:
                            mov_list.append(skel)
                            continue
                        aligner.push_moving(skel)
                        if state["T"] is not None:
                            _write_aligned(rec, tree, None, skel, state, config, markers)
        if batch:
            if not ref_list or not mov_list:
                raise RecordingError("one of the skeleton streams is empty")
            res = hf.align_sequence(ref_list, mov_list, config)
            with Progress(len(res), "writing the alignment", enabled=progress) as bar:
                for i in range(len(res)):
                    on_step(res.step(i))
                    if i % 5000 == 0:
                        bar.update(5000)
            R_in, t_in = res.transform_at([m.stamp for m in mov_list])
            for m, R, tt in zip(mov_list, R_in, t_in):
                if not np.isnan(tt[0]):
                    _write_aligned(rec, tree, hf.Transform(R, tt, check=False), m, state, config, markers)
        else:
            aligner.flush()
            summary.counters = dict(aligner.counters)
        summary.skipped = dict(skipped)
        summary.messages_written = rec.count
        summary.residual_median_m = float(np.median(residuals)) if residuals else math.nan
    if not stamps:
        raise RecordingError(
            f"no frame of {source} could be aligned ({summary.steps:,} steps of {ref_topic} against {mov_topic}"
            + (", skipped: " + ", ".join(f"{n:,} {r}" for r, n in sorted(skipped.items(), key=lambda kv: -kv[1])))
            + "); check the topics and the configuration"
        )
    if state["T"] is not None:
        summary.final_transform = state["T"]
        summary.reference_root, summary.moving_root = state["roots"]
    if stamps:
        summary.drift = hf.estimate_drift(np.asarray(stamps), np.asarray(rotations), np.asarray(translations))
        summary.drift_translation_mm_s = summary.drift.translation_mm_s
        summary.drift_rotation_mrad_s = summary.drift.rotation_mrad_s
    return summary


def _ours_tf(msg, pair) -> bool:
    """Whether a ``/tf`` message holds only the transform ``pair`` (parent, child) that an earlier
    alignment wrote."""
    if pair is None:
        return False
    try:
        frames = M.tf_frames(msg.data)
    except hf.ProtocolError:
        return False  # not ours to judge: copied as it is
    return bool(frames) and all(f == pair for f in frames)


def _write_aligned(rec, tree, T_ref_mov, moving: hf.Skeleton, state, config, markers: bool) -> None:
    """The moving skeleton in the reference root frame, with the estimate in force."""
    if T_ref_mov is not None:
        ref_root, _, T_root = hf.root_transform(tree, T_ref_mov, state["ref_frame"], state["mov_frame"])
    else:
        T_root, (ref_root, _) = state["T"], state["roots"]
    # T_root maps the moving root frame into the reference root; the skeleton is in its own frame.
    cache = state.setdefault("to_root", {})
    f = moving.frame_id
    if f not in cache:  # None: the skeleton's frame is its tree's root (or in no tree)
        T_mm = tree.lookup(tree.root(f), f) if f in tree else None
        cache[f] = None if T_mm is None or T_mm.allclose(hf.Transform.identity(), atol=0.0) else T_mm
    T_mm = cache[f]
    aligned = moving.transformed(T_root if T_mm is None else T_root @ T_mm, ref_root)
    rec.write_skeleton("/hdtfusion/aligned_skeleton", aligned)
    if markers and round(moving.stamp * 10) != state.get("last_marker_decisecond"):
        state["last_marker_decisecond"] = round(moving.stamp * 10)  # 10 Hz is enough to look at
        rec.write_skeleton_markers(
            "/hdtfusion/aligned_markers", aligned, XSENS_BONES, ns="aligned", color=COLORS["aligned"]
        )
