"""ROS 2's names and QoS on DDS, as ``rmw`` implementations map them (no DDS library needed here).

A ROS 2 topic ``/ns/name`` is the DDS topic ``rt/ns/name``; a message type ``pkg/msg/Type`` is the
DDS type ``pkg::msg::dds_::Type_`` (every namespace of the interface name becomes a ``::`` scope, and
the type's own name gets the ``dds_`` scope and a trailing underscore). Services and actions use
other prefixes (``rq/``, ``rr/``) that hdtfusion does not speak.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from hdtfusion.errors import ConfigError

#: DDS prefix of ROS 2 topics.
TOPIC_PREFIX = "rt/"
#: The prefixes of ROS 2's other DDS topics (service requests and replies), which hdtfusion skips.
OTHER_PREFIXES = ("rq/", "rr/", "rs/", "ra/")

_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_TYPE_TOKEN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def dds_topic(ros_topic: str) -> str:
    """Return the DDS topic of a ROS 2 topic: ``/tf`` -> ``rt/tf``, ``/a/b/c`` -> ``rt/a/b/c``.

    A relative name (``tf``) is resolved in the root namespace, as for a node without one.

    Parameters
    ----------
    ros_topic : str
        A ROS 2 topic.

    Returns
    -------
    str
        The DDS topic.

    Raises
    ------
    ConfigError
        For a name ROS 2 refuses: empty, ``//``, a trailing ``/``, a token that starts with a digit
        or holds other than letters, digits and ``_``, or a ``~`` / ``{}`` substitution.
    """
    if not isinstance(ros_topic, str) or not ros_topic.strip("/"):
        raise ConfigError(f"not a ROS 2 topic name: {ros_topic!r}")
    body = ros_topic[1:] if ros_topic.startswith("/") else ros_topic
    tokens = body.split("/")
    bad = [t for t in tokens if not _TOKEN.match(t)]
    if bad or "__" in body:
        raise ConfigError(
            f"not a ROS 2 topic name: {ros_topic!r} (each part: a letter or _ then letters, digits, _; no '//', "
            "no trailing '/', no '__')"
        )
    return TOPIC_PREFIX + body


def ros_topic(dds_name: str) -> str | None:
    """Return the ROS 2 topic of a DDS topic (``rt/tf`` -> ``/tf``), or None for another DDS topic.

    Parameters
    ----------
    dds_name : str
        A DDS topic.

    Returns
    -------
    str or None
        As above.
    """
    if not dds_name.startswith(TOPIC_PREFIX) or len(dds_name) == len(TOPIC_PREFIX):
        return None
    return "/" + dds_name[len(TOPIC_PREFIX) :]


def dds_type(ros_type: str) -> str:
    """Return the DDS type name of a ROS 2 interface.

    ``tf2_msgs/msg/TFMessage`` -> ``tf2_msgs::msg::dds_::TFMessage_``; ``pkg/Type`` is read as
    ``pkg/msg/Type``.

    Parameters
    ----------
    ros_type : str
        A ROS 2 interface.

    Returns
    -------
    str
        The DDS type name.
    """
    parts = ros_type.split("/") if isinstance(ros_type, str) else []
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) < 3 or not all(_TYPE_TOKEN.match(p) for p in parts):
        raise ConfigError(f"not a ROS 2 message type: {ros_type!r} (expected pkg/msg/Type)")
    *scopes, name = parts
    return "::".join([*scopes, "dds_", name + "_"])


def ros_type(dds_name: str) -> str | None:
    """Return the ROS 2 interface of a DDS type name, or None.

    The ROS 2 interface of a DDS type name (the inverse of :func:`dds_type`), or None when the
    name does not follow ROS 2's mapping.

    Parameters
    ----------
    dds_name : str
        A DDS type name.

    Returns
    -------
    str or None
        As above.
    """
    parts = dds_name.split("::")
    if len(parts) < 4 or parts[-2] != "dds_" or not parts[-1].endswith("_") or len(parts[-1]) < 2:
        return None
    return "/".join([*parts[:-2], parts[-1][:-1]])


@dataclass(frozen=True)
class QosProfile:
    """The three QoS policies ROS 2 profiles set: reliability, durability and history depth."""

    reliable: bool = True
    transient_local: bool = False
    depth: int = 10

    def describe(self) -> str:
        """Describe the profile in words (reliability, durability, depth).

        Returns
        -------
        str
            As above.
        """
        rel = "reliable" if self.reliable else "best effort"
        dur = "transient local" if self.transient_local else "volatile"
        return f"{rel}, {dur}, keep last {self.depth}"


#: ROS 2's default profile for topics (``rmw_qos_profile_default``).
DEFAULT = QosProfile()
#: ROS 2's sensor-data profile (``rmw_qos_profile_sensor_data``): best effort, keep last 5.
SENSOR_DATA = QosProfile(reliable=False, depth=5)
#: What tf2's static broadcaster and listener use on ``/tf_static``.
STATIC = QosProfile(transient_local=True, depth=1)


def qos_for(topic: str, reliability: str | None = None) -> QosProfile:
    """Return the QoS hdtfusion uses on ``topic``.

    ``/tf_static`` latched, the others ROS 2's default, or the sensor-data profile when ``reliability``
    is ``best_effort``.

    Parameters
    ----------
    topic : str
        The topic.
    reliability : str, optional
        ``best_effort`` for the sensor-data profile.

    Returns
    -------
    QosProfile
        The profile.
    """
    if topic == "/tf_static":
        return STATIC
    if reliability in (None, "reliable"):
        return DEFAULT
    if reliability == "best_effort":
        return SENSOR_DATA
    raise ConfigError(f"expected reliable or best_effort, got {reliability!r}", key="reliability")


__all__ = [
    "DEFAULT",
    "OTHER_PREFIXES",
    "SENSOR_DATA",
    "STATIC",
    "TOPIC_PREFIX",
    "QosProfile",
    "dds_topic",
    "dds_type",
    "qos_for",
    "ros_topic",
    "ros_type",
]
