"""A simulated session as the devices' adapters would have recorded it: an MCAP file with ROS 2 messages."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ...joints import KINECT_BONES
from ...progress import Progress

if TYPE_CHECKING:
    from .scenario import SimulatedSession

__all__ = ["PHYSIOLOGY_TOPICS", "write_session"]

#: Where a simulated session's physiological streams are written.
PHYSIOLOGY_TOPICS = {"ecg": "/polar_h10/ecg", "rr": "/polar_h10/rr", "ch1_eda": "/plux/ch1_eda"}


def write_session(path, session: SimulatedSession, *, progress: bool = True, markers: bool = True) -> int:
    """Write a simulated :class:`hdtfusion.app.sim.SimulatedSession` as a ROS 2 recording.

    Topics: ``/markerless/skeleton`` (StampedSkeleton in ``depth_camera_link``), ``/xsens/skeleton``
    (in ``xsens``), ``/tf_static`` (``world`` ← ``depth_camera_link``), and with ``markers``
    ``/markerless/markers`` (MarkerArray at 10 Hz for a quick look in Foxglove), and the worker's
    physiology as the devices' adapters record it (``/polar_h10/ecg``, ``/polar_h10/rr``,
    ``/plux/ch1_eda``). Returns the number of messages written.
    """
    from hdtfusion.adapters.mcap_io import COLORS, Recorder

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
