"""Live-session measurements: skeleton arrival -> aligned skeleton on LSL, and the CPU share of a
4-stream session (markerless 30 Hz, inertial 60 Hz, ECG 130 Hz through the Polar protocol code, EDA
1000 Hz) recorded to MCAP and shared on LSL and Foxglove, all paced in real time.

LSL stays on this machine (liblsl's machine scope, a session id of this run). The consumer is a
separate process, as another LSL application would be; ``local_clock()`` is the same monotonic clock
in both processes, so ``receipt - sample timestamp`` is the end-to-end latency.
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _consumer(options: dict, source_id: str, seconds: float, queue) -> None:
    from hdtfusion.adapters.lsl import configure

    lsl = configure(**options)
    found = lsl.resolve_byprop("source_id", source_id, 1, 20.0)
    if not found:
        queue.put(None)
        return
    inlet = lsl.StreamInlet(found[0])
    inlet.open_stream(10.0)
    queue.put("ready")
    lat = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sample, ts = inlet.pull_sample(timeout=0.5)
        if sample is not None:
            lat.append(lsl.local_clock() - ts)
    inlet.close_stream()
    queue.put(lat)


async def _skeleton_source(options: dict):
    """The simulator's live source in real time, each skeleton re-stamped with its arrival (host time)."""
    from hdtfusion.app import live

    opts = {"speed": 1.0, "duration_s": float(options.get("duration_s", 60.0)), "seed": 1, "outage_s": 0}
    opts["physiology"] = False  # the session has its own strap and EDA sources
    async for item in live.sim_source(opts):
        now = time.time()
        s = item.payload
        s = type(s)(s.ids, s.positions, now, s.frame_id, s.confidences, s.skeleton_id, check=False)
        yield live.Item(item.stream, item.kind, now, s, item.role)


async def _eda_source(options: dict):
    """1000 Hz EDA in 100-sample chunks, 10 per second."""
    from hdtfusion.app import live

    rng = np.random.default_rng(0)
    wall0 = time.monotonic()
    for k in range(10**9):
        due = (k + 1) * 0.1 - (time.monotonic() - wall0)
        if due > 0:
            await asyncio.sleep(due)
        now = time.time()
        stamps = now - np.arange(99, -1, -1) / 1000.0
        values = 2.0 + 0.01 * rng.standard_normal(100)
        yield live.Item(
            "ch1_eda",
            "signal",
            now,
            {"sensor": "eda", "unit": "uS", "stamps": stamps, "values": values, "sample_rate": 1000.0},
        )


def _session_config(lsl_options: dict, out: Path, fox: bool) -> dict:
    sys.path.insert(0, str(ROOT))
    from tests.fake_polar import FakeH10, find

    session = {"status": False, "output": str(out), "lsl": {"prefix": "bench", **lsl_options}}
    if fox:
        session["foxglove"] = {"host": "127.0.0.1", "port": 0}
    return {
        "session": session,
        "sources": [
            {"kind": "bench_skeletons", "name": "mocap", "duration_s": 120.0},
            {
                "kind": "polar_h10",
                "address": "A0:9E:1A:00:00:01",
                "ecg": True,
                "hr": True,
                "timeout": 5.0,
                "client_factory": FakeH10(frames=10**6, period=73 / 130),
                "device_finder": find,
            },
            {"kind": "bench_eda", "name": "plux"},
        ],
    }


def run(record, note, seconds: float = 20.0) -> None:
    """Run the session for ``seconds`` and record the latency and CPU rows."""
    try:
        import pylsl  # noqa: F401
    except ImportError:
        note("live session", "skipped: the [lsl] extra is not installed")
        return
    import tempfile

    from hdtfusion.adapters.lsl import configure

    from hdtfusion.app import live

    options = {"scope": "machine", "session_id": f"hdtfusion-bench-{os.getpid()}"}
    configure(**options)
    live.register_source("bench_skeletons", _skeleton_source)
    live.register_source("bench_eda", _eda_source)
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    consumer = ctx.Process(target=_consumer, args=(options, "bench:mocap/aligned", seconds, queue), daemon=True)

    push_s: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        config = _session_config(options, Path(tmp) / "bench.mcap", fox=True)

        async def main():
            async with live.Session(config) as s:
                lsl_sink = next(k for k in s.sinks if hasattr(k, "write_aligned") and hasattr(k, "outlets"))
                original = lsl_sink.write_aligned

                def timed_write(source, skel):
                    original(source, skel)
                    push_s.append(time.time() - skel.stamp)  # arrival -> sample handed to liblsl

                lsl_sink.write_aligned = timed_write
                await s.wait(duration=3.0)  # warm-up: the estimate exists, the outlets are open
                consumer.start()
                while queue.empty():
                    await asyncio.sleep(0.05)
                if queue.get() is None:
                    raise RuntimeError("the consumer found no aligned-skeleton stream")
                push_s.clear()
                cpu0, wall0 = time.process_time(), time.monotonic()
                await s.wait(duration=seconds)
                cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
                return s, cpu, wall

        s, cpu, wall = asyncio.run(main())
    lat = queue.get(timeout=30)
    consumer.join(10)
    lat_us = np.array(lat) * 1e6
    push_us = np.array(push_s) * 1e6
    record(
        "live: arrival -> aligned skeleton on an LSL inlet", lat_us, f"n = {lat_us.size:,} another process, loopback"
    )
    record("live: arrival -> aligned skeleton pushed to liblsl", push_us, f"n = {push_us.size:,} in the session")
    counts = ", ".join(f"{k} {v.pace().strip()}" for k, v in sorted(s.stats.items()) if v.count)
    note(
        "live: CPU share, 4-stream session",
        f"{100 * cpu / wall:.1f} % of one core over {wall:.0f} s (MCAP + LSL + Foxglove; {counts})",
    )
