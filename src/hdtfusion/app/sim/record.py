"""A simulated session as the devices' adapters would have recorded it: an MCAP file with ROS 2 messages."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...joints import KINECT_BONES
from ...progress import Progress

if TYPE_CHECKING:
    from .scenario import SimulatedSession

__all__ = ["PHYSIOLOGY_TOPICS", "XDF_LSL_EPOCH", "operator_topics", "write_session", "write_session_xdf"]

#: Where a simulated session's physiological streams are written.
PHYSIOLOGY_TOPICS = {"ecg": "/polar_h10/ecg", "rr": "/polar_h10/rr", "ch1_eda": "/plux/ch1_eda"}


def write_session(path, session: SimulatedSession, *, progress: bool = True, markers: bool = True) -> int:
    """Write a simulated :class:`hdtfusion.app.sim.SimulatedSession` as a ROS 2 recording.

    Topics: ``/markerless/skeleton`` (StampedSkeleton in ``depth_camera_link``), ``/xsens/skeleton``
    (in ``xsens``), ``/tf_static`` (``world`` ← ``depth_camera_link``), and with ``markers``
    ``/markerless/markers`` (MarkerArray at 10 Hz for a quick look in Foxglove), and the worker's
    physiology as the devices' adapters record it (``/polar_h10/ecg``, ``/polar_h10/rr``,
    ``/plux/ch1_eda``). A cell's other operators (``co_workers``) are in ``/markerless/skeleton``
    with everybody in view; operator ``n``'s suit is ``/xsens<n>/skeleton`` (frame ``xsens<n>``) and
    their physiology ``/polar_h10_<n>/ecg`` and so on (:func:`operator_topics`). Returns the number
    of messages written.

    Parameters
    ----------
    path : str or os.PathLike
        The MCAP file.
    session : SimulatedSession
        The session.
    progress : bool
        Show a progress line.
    markers : bool
        Also write the skeletons as MarkerArrays.

    Returns
    -------
    int
        The messages written.
    """
    import heapq

    from hdtfusion.adapters.mcap_io import COLORS, Recorder

    everyone = [session, *session.co_workers]
    total = int(session.markerless_has_body.sum()) + session.inertial_stamps.size * len(everyone)
    with Recorder(path) as rec, Progress(total, f"writing {path}", enabled=progress) as bar:
        t0 = float(min(session.markerless_stamps[0], session.inertial_stamps[0]))
        rec.write_transforms([("world", "depth_camera_link", session.T_world_camera)], t0, static=True)
        n_ref = 0
        if session.co_workers:  # who the streams belong to
            import json

            from hdtfusion.adapters.mcap_io import OPERATORS_METADATA

            whose = {f"operator {n}": {("eda" if k == "ch1_eda" else k): v for k, v in operator_topics(n).items()}
                     for n in range(1, len(everyone) + 1)}  # fmt: skip
            rec.add_metadata(OPERATORS_METADATA, {k: json.dumps(v) for k, v in whose.items()})
        suits = [_suit(op, n) for n, op in enumerate(everyone[1:], start=2)]
        if session.second_camera_positions is not None:  # the second tracker, uncalibrated: no static
            suits.append(_second_camera(session))
        merged = heapq.merge(((*e, "") for e in session.events()), *suits, key=lambda e: (e[0], e[1]))
        for k, (_, is_reference, s, topic) in enumerate(merged):
            if topic:
                rec.write_skeleton(topic, s)
            elif is_reference:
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
        for n, op in enumerate(everyone, start=1):
            physiology = getattr(op, "physiology", None)
            if physiology is not None:
                named = operator_topics(n)
                for _, stream, fields in physiology.chunks(session.config.start_time):
                    rec.write_signal(named[stream], **fields)
        return rec.count


def operator_topics(n: int) -> dict[str, str]:
    """Return where the simulated recording puts operator ``n``'s streams (``n`` from 1).

    Parameters
    ----------
    n : int
        The operator.

    Returns
    -------
    dict
        ``inertial`` (the suit's skeleton topic) and the physiology's ``ecg``, ``rr`` and
        ``ch1_eda``: :data:`PHYSIOLOGY_TOPICS` for the first operator, with ``_<n>`` after the
        device's name for the others.
    """
    if n == 1:
        return {"inertial": "/xsens/skeleton", **PHYSIOLOGY_TOPICS}
    topics = {k: v.replace("/polar_h10/", f"/polar_h10_{n}/").replace("/plux/", f"/plux_{n}/")
              for k, v in PHYSIOLOGY_TOPICS.items()}  # fmt: skip
    return {"inertial": f"/xsens{n}/skeleton", **topics}


def _second_camera(session: SimulatedSession):
    """Yield the second tracker's frames as ``(stamp, 1, skeleton, topic)`` events, in its own frame."""
    from ...skeleton import Skeleton

    assert session.second_camera_positions is not None and session.second_camera_stamps is not None
    for k in range(session.second_camera_stamps.size):
        stamp = float(session.second_camera_stamps[k])
        yield (stamp, 1, Skeleton(session.markerless_ids, session.second_camera_positions[k], stamp,
                                  "camera2_depth_camera_link", session.markerless_confidences[k], system="kinect"),
               "/markerless2/skeleton")  # fmt: skip


def _suit(op: SimulatedSession, n: int):
    """Operator ``n``'s suit as ``(stamp, 0, skeleton, topic)`` events, in frame ``xsens<n>``."""
    topic = operator_topics(n)["inertial"]
    return ((s.stamp, 0, s, topic) for s in op.inertial_skeletons(f"xsens{n}"))


#: The Unix time of the simulated recorder's LSL clock zero (LSL clocks count from the host's boot).
XDF_LSL_EPOCH = 1767200000.0


def write_session_xdf(path, session: SimulatedSession, *, prefix: str = "hdtfusion") -> int:
    """Write a simulated session as LabRecorder would record hdtfusion's LSL streams of it.

    The two skeletons as MoCap streams (``<prefix>:markerless/skeleton``, ``<prefix>:xsens/skeleton``,
    metres, NaN for joints out of view) and the physiology as numeric streams
    (``<prefix>:polar_h10/ecg``, ...), described by the live outlets' own descriptions
    (:func:`hdtfusion.adapters.lsl.stream_header`: ``hdtfusion convert`` puts each back on its topic and
    maps the LSL clock to Unix time), with a clock offset every 5 s. Returns the samples written.

    Parameters
    ----------
    path : str or os.PathLike
        The XDF file.
    session : SimulatedSession
        The session.
    prefix : str
        The streams' name prefix.

    Returns
    -------
    int
        The samples written.
    """
    import numpy as np

    from hdtfusion.adapters.lsl import signal_header, skeleton_header
    from hdtfusion.adapters.xdf.writer import XdfWriter

    from ...skeleton import Skeleton

    w = XdfWriter()
    offset = XDF_LSL_EPOCH  # Unix - LSL clock
    total = 0
    hb = session.markerless_has_body
    first = next(session.markerless_skeletons())
    streams = [
        ("markerless/skeleton", "reference", session.markerless_stamps[hb], session.markerless_positions[hb], first),
        ("xsens/skeleton", "moving", session.inertial_stamps, session.inertial_positions, None),
    ]
    for sid, (key, role, stamps, P, skel) in enumerate(streams, start=1):
        if skel is None:
            skel = Skeleton(session.inertial_ids, P[0], float(stamps[0]), "xsens", system="xsens")
        w.add_stream_header(sid, skeleton_header(prefix, key, skel, role, offset))
        w.samples(sid, stamps - offset, P.reshape(len(P), -1))
        total += len(stamps)
    physiology = getattr(session, "physiology", None)
    if physiology is not None:
        by_stream: dict[str, list[dict]] = {}
        for _, stream, fields in physiology.chunks(session.config.start_time):
            by_stream.setdefault(stream, []).append(fields)
        for sid, (stream, chunks) in enumerate(by_stream.items(), start=len(streams) + 1):
            key = PHYSIOLOGY_TOPICS[stream].lstrip("/")
            values = np.concatenate([np.asarray(c["values"], dtype=float).reshape(-1) for c in chunks])
            stamps = np.concatenate([np.asarray(c["stamps"], dtype=float).reshape(-1) for c in chunks])
            w.add_stream_header(sid, signal_header(prefix, key, stream, chunks[0], 1, offset))
            w.samples(sid, stamps - offset, values[:, None])
            total += len(stamps)
    t0, t1 = float(session.inertial_stamps[0]), float(session.inertial_stamps[-1])
    for sid in sorted(w.formats):
        for t in np.arange(t0, t1 + 5.0, 5.0):
            w.clock_offset(sid, t - offset, 0.0)  # the streams came from this host: no offset
    w.save(path)
    return total
