"""A live session: sources -> streaming aligner -> recording, with one host clock.

``hdtfusion live --config session.yaml`` and ``hdtfusion.app.live.Session(config)`` (an async context manager)
start the configured sources, run the streaming aligner on the two skeleton streams, record every
item, restart a failing source with exponential backoff while the others go on, and stop every
source and close the recording on exit or Ctrl-C.

Sources and sinks are found by name. The core provides ``sim`` (a simulated session played in real
time or faster); adapters register theirs as entry points (groups ``hdtfusion.live_sources`` and
``hdtfusion.live_sinks`` in pyproject), so the core never imports an adapter.

Configuration (YAML)::

    session:
      duration: 60
      output: live.mcap             # the MCAP recording (extra mcap)
      status: true                  # the live terminal view
      foxglove: {host: 127.0.0.1, port: 8765}     # extra foxglove; loopback unless allow_remote
      lsl: {prefix: hdtfusion, scope: null}       # extra lsl; scope machine keeps it on this host
      ros2: {domain_id: 0, scope: machine}        # extra ros2: /tf, indicators, ... on a ROS 2 graph
    aligner: lab_default            # or a mapping of AlignerConfig fields
    sources:
      - {kind: sim, speed: 4.0, duration_s: 120}
      - {kind: mcap_replay, path: rec.mcap, speed: 1.0}
      - {kind: lsl_skeleton, stream_type: MoCap, system: kinect, role: reference}
      - {kind: xsens_udp, port: 9763}
      - {kind: polar_h10, address: "A0:9E:1A:12:34:56", ecg: true, hr: true}
      - {kind: plux, address: "BTH00:07:80:4D:2E:76", channels: {1: eda}, rate: 1000}
      - {kind: ros2, topic: /xsens/skeleton, type: hiros_skeleton_msgs/msg/StampedSkeleton, role: moving}

Every inertial (``moving``) skeleton that arrives once an estimate exists is mapped through it and
handed to the sinks as the aligned skeleton (``write_aligned``: MCAP ``/hdtfusion/aligned_skeleton``,
the LSL ``aligned`` outlet).

The package's rooms: :mod:`.config` (the session file, checked whole), :mod:`.plugins` (sources and
sinks found by name), :mod:`.session` (:class:`Session`, the running session), :mod:`.simulated`
(the ``sim`` source) and :mod:`.runner` (:func:`run`, the command's job with its signal handling).
"""

from __future__ import annotations

from ...streams import ClockMapping, ClockWatch, Item
from .config import LiveConfig, SourceSpec
from .plugins import register_source, sink_class, source_factory
from .runner import STARTED, run
from .session import Session, StreamStats
from .simulated import sim_source  # (importing it registers the ``sim`` source)

__all__ = [
    "STARTED",
    "ClockMapping",
    "ClockWatch",
    "Item",
    "LiveConfig",
    "Session",
    "SourceSpec",
    "StreamStats",
    "register_source",
    "run",
    "sim_source",
    "sink_class",
    "source_factory",
]
