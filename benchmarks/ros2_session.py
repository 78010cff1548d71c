"""A live session on a ROS 2 graph, measured: skeleton arrival -> ``/tf`` received.

Three parties on one host, confined to loopback (the ``machine`` scope): this process plays a
simulated recording's two skeleton topics onto a fresh ROS domain at the recorded pace and
subscribes to ``/tf``; ``hdtfusion live``, in a second process, reads the two topics with ``ros2``
sources and publishes its estimate with the ``ros2`` sink. A step for the reference skeleton
stamped ``s`` can be made once that skeleton and the first inertial skeleton stamped ``>= s`` have
arrived (the aligner's nearest pairing), so its latency is the time from the later of those two
publications to the ``/tf`` message's arrival here; both times are read from this process's clock.
"""

from __future__ import annotations

import bisect
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


def run(record, note, seconds: float = 20.0, domain: int = 217) -> None:
    from hdtfusion.adapters.mcap_io import messages as M
    from hdtfusion.adapters.ros2 import live as L
    from hdtfusion.adapters.ros2 import names as N
    from hdtfusion.adapters.ros2 import tools

    from hdtfusion.app.sim import ScenarioConfig, simulate
    from hdtfusion.app.sim.record import write_session

    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "s.mcap"
        write_session(rec, simulate(ScenarioConfig(duration_s=seconds, seed=3, outage_s=0)), progress=False)
        cfg = Path(tmp) / "s.yaml"
        cfg.write_text(
            f"session: {{status: false, ros2: {{domain_id: {domain}, publish: [tf]}}}}\n"
            "sources:\n"
            "  - {kind: ros2, topic: /markerless/skeleton, type: hiros_skeleton_msgs/msg/StampedSkeleton,"
            " system: kinect, role: reference}\n"
            "  - {kind: ros2, topic: /xsens/skeleton, type: hiros_skeleton_msgs/msg/StampedSkeleton, role: moving}\n"
        )
        live = subprocess.Popen(
            [sys.executable, "-m", "hdtfusion", "live", "--config", str(cfg), "--duration", str(seconds + 30)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env={**os.environ, "CYCLONEDDS_URI": ""},
        )
        graph = L.shared_graph(domain, "machine")
        arrivals: dict[int, float] = {}
        codec = L.codec_for(M.ROS_NAMES["TFMessage"])

        def on_tf(data: bytes, _ns: int) -> None:
            now = time.time()
            stamp = codec.decode("tf2_msgs/TFMessage", data)["transforms"][0]["header"]["stamp"]
            arrivals[stamp["sec"] * 1_000_000_000 + stamp["nanosec"]] = now

        reader = graph.reader("/tf", M.ROS_NAMES["TFMessage"], N.DEFAULT, on_tf)
        sent: dict[str, list[tuple[int, float]]] = {"/markerless/skeleton": [], "/xsens/skeleton": []}

        def on_message(topic: str, stamp: float) -> None:
            sent[topic].append((round(stamp * 1e9), time.time()))

        time.sleep(2.0)  # the session starts and its readers are discovered
        th = threading.Thread(
            target=tools.play,
            args=(rec, graph),
            kwargs={"topics_": list(sent), "on_message": on_message, "wait_s": 20.0},
        )
        th.start()
        th.join()
        time.sleep(1.0)
        live.terminate()
        live.wait(30)
        reader.close()
    mov = sent["/xsens/skeleton"]
    mov_ns = [s for s, _ in mov]
    got = np.array(sorted(arrivals))  # header stamps went through float seconds: matched within 2 µs
    lat = []
    for s, t_ref in sent["/markerless/skeleton"]:
        k = bisect.bisect_left(mov_ns, s)
        j = int(np.searchsorted(got, s))
        near = [i for i in (j - 1, j) if 0 <= i < got.size and abs(int(got[i]) - s) <= 2000]
        if k == len(mov) or not near:
            continue  # resolved only at the end of the stream
        lat.append((arrivals[int(got[near[0]])] - max(t_ref, mov[k][1])) * 1e6)
    us = np.asarray(lat)
    record(
        "ros2: skeleton arrival -> /tf received (3 processes)",
        us,
        f"{us.size:,} steps of {len(sent['/markerless/skeleton']):,}",
    )
    note("ros2: the graph", "loopback only (machine scope), Cyclone DDS, reliable, keep last 10")
