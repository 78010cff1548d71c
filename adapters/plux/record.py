"""``hdtfusion plux record``: a hub to MCAP (with the mcap extra) or CSV, with live values."""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

from .hub import PluxHub
from .live import chunk_signals
from .vendor import PluxError


def parse_channel(text: str) -> tuple[int, str]:
    """``"1:eda"`` -> ``(1, "eda")``."""
    port, _sep, sensor = text.partition(":")
    try:
        return int(port), (sensor or "adc").strip().lower()
    except ValueError:
        raise PluxError(f"--channel expects PORT:SENSOR like 1:eda, got {text!r}") from None


def record(
    address: str,
    out,
    channels: dict,
    *,
    rate: int = 1000,
    resolution: int = 16,
    duration: float | None = None,
    api_path: str | None = None,
    live: bool = True,
) -> dict:
    """Record until ``duration`` seconds or Ctrl-C; returns ``{"samples": n, "gaps": n}``."""
    out = Path(out)
    rec = None
    writer = None
    if out.suffix == ".mcap":
        try:
            from hdtfusion.adapters.mcap_io import Recorder

            rec = Recorder(out).__enter__()
        except ImportError:
            print("the [mcap] extra is not installed: writing CSV instead", file=sys.stderr)
    csv_file = None
    if rec is None:
        csv_file = open(out.with_suffix(".csv"), "w", newline="")
        writer = csv.writer(csv_file)
        writer.writerow(["host_time_s", "sequence"] + [f"ch{p}_{s}" for p, s in sorted(channels.items())])
    t0 = time.monotonic()
    last = 0.0
    try:
        with PluxHub(address, channels, rate, resolution, api_path=api_path) as hub:
            for chunk in hub.chunks(max_samples=max(rate // 10, 1)):
                if rec is not None:
                    for stream, fields in chunk_signals(chunk, channels):
                        rec.write_signal(f"/plux/{stream}", **fields)
                else:
                    cols = [chunk.values[p] for p in sorted(channels)]
                    writer.writerows(zip(chunk.timestamps.round(6), chunk.sequence, *cols))
                now = time.monotonic()
                if live and now - last > 0.5:
                    last = now
                    vals = "  ".join(f"ch{p} {chunk.values[p][-1]:9.4f} {chunk.units[p]}" for p in sorted(channels))
                    print(
                        f"\r{now - t0:7.1f} s  {vals}  samples {hub.total_samples:,}  lost {hub.total_gaps}",
                        end="",
                        file=sys.stderr,
                        flush=True,
                    )
                if duration is not None and now - t0 >= duration:
                    break
            counts = {"samples": hub.total_samples, "gaps": hub.total_gaps}
    finally:
        if rec is not None:
            rec.__exit__(None, None, None)
        if csv_file is not None:
            csv_file.close()
        if live:
            print(file=sys.stderr)
    return counts


def run_record(args) -> int:
    channels = dict(parse_channel(c) for c in (args.channel or ["1:eda"]))
    try:
        counts = record(
            args.address,
            args.output,
            channels,
            rate=args.rate,
            resolution=args.resolution,
            duration=args.duration,
            api_path=args.plux_api,
            live=not args.quiet,
        )
    except KeyboardInterrupt:
        print("stopped; the device was stopped and closed", file=sys.stderr)
        return 0
    print(f"recorded {counts['samples']:,} samples ({counts['gaps']} lost) into {args.output}")
    return 0
