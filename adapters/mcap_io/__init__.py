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
    OPERATORS_METADATA,
    OUTPUT_PREFIX,
    UNDERSTOOD,
    RecordingError,
    TopicInfo,
    file_info,
    first_skeletons,
    guess_cell_topics,
    guess_skeleton_topics,
    iter_raw,
    iter_transforms,
    read_frame_tree,
    read_indicators,
    read_metadata,
    read_operators,
    read_signals,
    read_skeletons,
    recording_status,
    time_span,
    topics,
)
from .recorder import COLORS, Recorder
from .recovery import recover
from .series import SkeletonSeries, Streams, read_skeleton_series, read_streams

__all__ = [
    "COLORS",
    "DEFINITIONS",
    "OPERATORS_METADATA",
    "OUTPUT_PREFIX",
    "ROS_NAMES",
    "UNDERSTOOD",
    "Recorder",
    "RecordingError",
    "SkeletonSeries",
    "Streams",
    "TopicInfo",
    "file_info",
    "first_skeletons",
    "guess_cell_topics",
    "guess_skeleton_topics",
    "iter_raw",
    "iter_transforms",
    "read_frame_tree",
    "read_indicators",
    "read_metadata",
    "read_operators",
    "read_signals",
    "read_skeleton_series",
    "read_skeletons",
    "read_streams",
    "recording_status",
    "recover",
    "schema_for",
    "time_span",
    "topics",
]
