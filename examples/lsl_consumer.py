"""Receive the aligned inertial skeleton and the alignment transform of a live session over LSL.

Run ``hdtfusion live --config examples/live_session.yaml`` first (it publishes on this machine only,
session id ``hdtfusion-example``), then ``python examples/lsl_consumer.py``. On another machine of the
lab network, drop the two ``configure`` arguments and the session's ``scope: machine``.
"""

from __future__ import annotations

import time

import numpy as np
from hdtfusion.adapters.lsl import MocapLayout, channels_of, configure


def main(seconds: float = 10.0) -> None:
    lsl = configure("machine", "hdtfusion-example")
    found = lsl.resolve_byprop("source_id", "hdtfusion:sim/aligned", 1, 10.0)
    if not found:
        raise SystemExit("no aligned-skeleton stream: is `hdtfusion live --config examples/live_session.yaml` running?")
    inlet = lsl.StreamInlet(found[0])
    info = inlet.info(5.0)
    layout = MocapLayout.from_channels(channels_of(info), "xsens")
    offset = float(info.desc().child("hdtfusion").child_value("unix_minus_lsl_clock_s"))
    frame = info.desc().child("hdtfusion").child_value("frame_id")
    print(f"{info.name()}: {len(layout.ids)} segments in frame {frame}")
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sample, ts = inlet.pull_sample(timeout=1.0)
        if sample is None:
            continue
        skel = layout.skeleton(np.asarray(sample), ts + offset, frame)
        pelvis = skel.position_of([1])[0]
        print(f"{time.strftime('%H:%M:%S', time.gmtime(skel.stamp))}  pelvis {np.round(pelvis, 3)} m")
        time.sleep(0.5)  # print twice a second; the inlet keeps buffering
        inlet.flush()
    inlet.close_stream()


if __name__ == "__main__":
    main()
