"""A ROS 2 peer without ROS: topics over DDS (extra ``ros2``: Eclipse Cyclone DDS's ``cyclonedds``).

- :class:`~.live.Ros2Sink` and :func:`~.live.ros2_source`: ``hdtfusion live`` on a ROS 2 graph
  (``session.ros2`` and sources of kind ``ros2``), one DDS participant per session.
- :class:`~.graph.Graph`: a participant that speaks ROS 2's mapping (:mod:`.names`) and carries the
  MCAP adapter's CDR bytes unchanged, so one ``.msg`` definition serves files and the graph.
- :mod:`.tools`: ``hdtfusion ros2 topics | echo | play | record``.

Importing this package does not import ``cyclonedds``; using a participant without the extra
raises :class:`~hdtfusion.MissingExtraError` naming ``hdtfusion[ros2]``.
"""

from .names import DEFAULT, SENSOR_DATA, STATIC, QosProfile, dds_topic, dds_type, qos_for, ros_topic, ros_type

__all__ = [
    "DEFAULT",
    "SENSOR_DATA",
    "STATIC",
    "QosProfile",
    "dds_topic",
    "dds_type",
    "qos_for",
    "ros_topic",
    "ros_type",
]
