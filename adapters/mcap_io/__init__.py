"""MCAP recordings with ROS 2 messages, without ROS.

Read ``hiros_skeleton_msgs`` skeletons, the Azure Kinect driver's ``MarkerArray`` body tracking and
``tf2_msgs/TFMessage`` calibrations; write skeletons, transforms, alignment diagnostics, 3D markers
and physiological signals that ``ros2 bag`` and Foxglove open. Messages are decoded with the schema
embedded in the file; the common skeleton layout has a fast path. Needs the ``mcap`` extra:
``python -m pip install "hdtfusion[mcap]"``.

Examples
--------
>>> from hdtfusion.adapters import mcap_io          # doctest: +SKIP
>>> for skeleton in mcap_io.read_skeletons("session.mcap", "/k01/skeleton"):   # doctest: +SKIP
...     ...
"""

from .messages import DEFINITIONS, ROS_NAMES, schema_for
from .reader import (
    UNDERSTOOD,
    RecordingError,
    TopicInfo,
    iter_raw,
    iter_transforms,
    read_frame_tree,
    read_indicators,
    read_signals,
    read_skeletons,
    recording_status,
    topics,
)
from .recorder import Recorder
from .session import PHYSIOLOGY_TOPICS, AlignSummary, align_recording, guess_skeleton_topics, recover, write_session

__all__ = [
    "DEFINITIONS",
    "PHYSIOLOGY_TOPICS",
    "ROS_NAMES",
    "UNDERSTOOD",
    "AlignSummary",
    "Recorder",
    "RecordingError",
    "TopicInfo",
    "align_recording",
    "guess_skeleton_topics",
    "iter_raw",
    "iter_transforms",
    "read_frame_tree",
    "read_indicators",
    "read_signals",
    "read_skeletons",
    "recording_status",
    "recover",
    "schema_for",
    "topics",
    "write_session",
]
