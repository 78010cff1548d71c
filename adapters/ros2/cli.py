"""``hdtfusion ros2 topics | echo | play | record``: the command-line side of :mod:`.tools`."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from hdtfusion.outputs import SafeOutput

from .live import exposure_notice, shared_graph
from .names import dds_topic
from .tools import RecordInterrupted, discover, echo, play, record, topic_type


def run(args: argparse.Namespace) -> int:
    """Run one ``hdtfusion ros2`` subcommand (its arguments parsed by the application).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status.
    """
    named: dict[str, list] = {"echo": [getattr(args, "topic", None)], "record": getattr(args, "topics", None) or []}
    for topic in named.get(args.ros2_command, []):
        dds_topic(topic)  # "bad topic" is refused before the graph is joined, as ros2 refuses it
    graph = shared_graph(args.domain, args.scope)
    print(exposure_notice(graph), file=sys.stderr)  # the configuration, and who can reach it
    cmd = args.ros2_command
    if cmd == "topics":
        rows = discover(graph, args.wait)
        if args.json:
            print(json.dumps([{"topic": t, "type": ty, "publishers": p, "subscribers": s} for t, ty, p, s in rows]))
        elif not rows:
            print(f"no ROS 2 topic seen within {args.wait:g} s on domain {graph.domain_id}", file=sys.stderr)
        for t, ty, p, s in [] if args.json else rows:
            print(f"{t}  [{ty}]  {p} publisher(s), {s} subscriber(s)")
        return 0
    if cmd == "echo":
        t0 = time.monotonic()  # --timeout bounds the whole command, the wait for a publisher included
        wait = args.wait if args.timeout is None else min(args.wait, args.timeout)
        ros_type = args.type or topic_type(graph, args.topic, wait)
        left = None if args.timeout is None else max(args.timeout - (time.monotonic() - t0), 0.0)
        n = echo(graph, args.topic, ros_type, print, count=args.count, timeout_s=left, full=args.full)
        if args.count is not None and n < args.count:
            print(f"{n} of {args.count} message(s) before the timeout ({args.timeout:g} s)", file=sys.stderr)
            return 1
        return 0
    if cmd == "play":
        n = play(args.recording, graph, rate=args.rate, loop=args.loop, topics_=args.topic or None, wait_s=args.wait)
        print(f"{n:,} messages published from {args.recording}")
        return 0
    SafeOutput(args.output, force=args.force)  # an existing output is refused before waiting for publishers
    wanted = []
    for t in args.topics:
        if not args.type and args.wait is None:
            print(f"{t}: waiting for a publisher to tell its type (Ctrl-C to stop; or pass --type)", file=sys.stderr)
        wanted.append((t, args.type or topic_type(graph, t, math.inf if args.wait is None else args.wait)))
    try:
        n = record(
            graph,
            args.output,
            wanted,
            duration_s=args.duration,
            force=args.force,
            on_first=lambda topic: print(f"{topic}: recording (first message in)", file=sys.stderr, flush=True),
        )
    except RecordInterrupted as stop:
        kept = f"; what was recorded is in {stop.kept}" if stop.kept else ""
        print(f"{stop.ended} before the end of --duration: {args.output} was not written{kept}", file=sys.stderr)
        return 130
    print(f"{n:,} messages recorded to {args.output}")
    return 0


__all__ = ["run"]
