"""``hdtfusion ros2``: its parser (the work is in the ``ros2`` adapter, imported when it runs)."""

from __future__ import annotations

import argparse

from .commands import positive_int, positive_seconds


def cmd_ros2(args: argparse.Namespace) -> int:
    """Run ``hdtfusion ros2``."""
    from hdtfusion.adapters.ros2.cli import run

    return run(args)


def _factor(text: str) -> float:
    """Return an argparse type: a speed factor > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def add_ros2(sub) -> None:
    """Add ``hdtfusion ros2`` and its subcommands to the command line."""
    ros2 = sub.add_parser(
        "ros2",
        help="a ROS 2 graph without ROS: list topics, echo one, play a recording, record topics",
        description="Talk to a ROS 2 graph over DDS (Eclipse Cyclone DDS, extra ros2), without a ROS "
        "installation: the same topics and types as ROS 2 nodes. --scope machine (the default) keeps "
        "the traffic on this host; network uses its interfaces. See docs/ros2.md.",
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--domain", type=int, default=0, metavar="N", help="ROS domain id (default 0)")
    common.add_argument(
        "--scope", choices=("machine", "network"), default="machine", help="machine (default): loopback only"
    )
    rsub = ros2.add_subparsers(dest="ros2_command", metavar="SUBCOMMAND", required=True)
    tp = rsub.add_parser("topics", parents=[common], help="list the topics and types seen on the graph")
    tp.add_argument("--wait", type=positive_seconds, default=2.0, metavar="S", help="seconds of discovery (default 2)")
    tp.add_argument("--json", action="store_true", help="print the list as JSON")
    ec = rsub.add_parser("echo", parents=[common], help="print a topic's messages, one line each")
    ec.add_argument("topic", help="e.g. /tf")
    ec.add_argument("--type", metavar="PKG/msg/TYPE", help="the message type (default: as its publishers say)")
    ec.add_argument("--count", type=positive_int, metavar="N", help="stop after N messages")
    ec.add_argument(
        "--timeout", type=positive_seconds, metavar="S", help="stop after S seconds (the wait for a publisher included)"
    )
    ec.add_argument(
        "--full", action="store_true", help="print each message whole, a field a line (Indicators as name: value)"
    )
    ec.add_argument(
        "--wait", type=positive_seconds, default=5.0, metavar="S", help="seconds to find a publisher (default 5)"
    )
    pl = rsub.add_parser(
        "play",
        parents=[common],
        help="publish a recording's topics at its pace",
        description="Publish the messages of an MCAP recording on the graph in log-time order at the "
        "recorded pace, the bytes as recorded (their header stamps too), /tf_static latched.",
    )
    pl.add_argument("recording", metavar="REC.mcap")
    pl.add_argument("--rate", type=_factor, default=1.0, metavar="X", help="speed factor (default 1)")
    pl.add_argument("--loop", action="store_true", help="start again at the end (until Ctrl-C)")
    pl.add_argument("--topic", action="append", metavar="TOPIC", help="play only this topic (repeatable)")
    pl.add_argument(
        "--wait", type=positive_seconds, default=2.0, metavar="S", help="wait for subscribers up to S s (default 2)"
    )
    rc = rsub.add_parser(
        "record",
        parents=[common],
        help="record topics to MCAP (crash-consistent)",
        description="Record the topics to an MCAP file, written as OUT.partial.mcap and renamed OUT.mcap when "
        "complete. Without --duration the recording ends with Ctrl-C, SIGTERM or SIGHUP and is complete (exit 0); "
        "with it, a signal before the end keeps the partial file under its name (exit 130). A file cut by a "
        "crash stays readable (hdtfusion recover rewrites it whole).",
    )
    rc.add_argument("topics", nargs="+", metavar="TOPIC")
    rc.add_argument("-o", "--output", required=True, metavar="OUT.mcap")
    rc.add_argument("--type", metavar="PKG/msg/TYPE", help="the topics' type (default: as their publishers say)")
    rc.add_argument("--duration", type=positive_seconds, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    rc.add_argument(
        "--wait",
        type=positive_seconds,
        default=None,
        metavar="S",
        help="seconds to find a publisher of a topic given without --type (default: until one appears, as "
        "ros2 bag record waits)",
    )
    rc.add_argument("--force", action="store_true", help="replace an existing output (once the new one is complete)")
    ros2.set_defaults(func=cmd_ros2)
