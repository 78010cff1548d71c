"""``hdtfusion plux record``: a hub to MCAP (with the mcap extra) or CSV, with live values."""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path
from typing import Any

from hdtfusion.errors import require
from hdtfusion.outputs import SafeOutput, ended_normally, locations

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
    force: bool = False,
    outputs: list | None = None,
) -> dict:
    """Record until ``duration`` seconds or Ctrl-C; returns ``{"samples": n, "gaps": n}``.

    ``out`` ending in ``.mcap`` is an MCAP recording (extra ``mcap``), anything else one CSV file
    (``<out stem>.csv``). An existing output is refused unless ``force``. The vendor API is loaded
    and the hub connected before the file is opened; the file is written under its partial name
    (:class:`~hdtfusion.outputs.SafeOutput`) and renamed when the recording is complete
    (``duration`` reached, or Ctrl-C with no ``duration``). ``outputs``, if given, receives the
    :class:`SafeOutput`, so a caller can tell where the file went however the recording ended.
    """
    out = Path(out)
    if out.suffix == ".mcap":
        require("zstandard", "mcap", "recording to MCAP (or give a .csv output)")
        target = SafeOutput(out, force=force)
    else:
        target = SafeOutput(out.with_suffix(".csv"), force=force)
    if outputs is not None:
        outputs.append(target)
    sink = None
    t0 = time.monotonic()
    last = 0.0
    ended = "complete"
    try:
        with PluxHub(address, channels, rate, resolution, api_path=api_path) as hub:
            sink = _ChunkSink(target.partial, out.suffix == ".mcap", channels)
            for chunk in hub.chunks(max_samples=max(rate // 10, 1)):
                sink.write(chunk)
                now = time.monotonic()
                if live and now - last > 0.5:
                    last = now
                    _show(chunk, channels, now - t0, hub)
                if duration is not None and now - t0 >= duration:
                    break
            counts = {"samples": hub.total_samples, "gaps": hub.total_gaps}
    except KeyboardInterrupt:
        ended = "stopped by the user" if duration is None else "interrupted"
        raise
    except BaseException as exc:
        ended = f"failed: {type(exc).__name__}: {exc}"
        raise
    finally:
        if sink is not None:
            sink.close(ended)
        target.finish(ended_normally(ended))
        if live:
            print(file=sys.stderr)
    return counts


class _ChunkSink:
    """Where the chunks go: an MCAP recording (``/plux/<stream>`` signals) or one CSV file."""

    def __init__(self, path: Path, mcap: bool, channels: dict) -> None:
        self.channels = channels
        self.rec: Any = None
        self.csv_file: Any = None
        self.writer: Any = None
        if mcap:
            from hdtfusion.adapters.mcap_io import Recorder

            self.rec = Recorder(path).__enter__()  # SIGTERM ends it like Ctrl-C
        else:
            self.csv_file = open(path, "w", newline="")
            self.writer = csv.writer(self.csv_file)
            self.writer.writerow(["host_time_s", "sequence"] + [f"ch{p}_{s}" for p, s in sorted(channels.items())])

    def write(self, chunk) -> None:
        if self.rec is not None:
            for stream, fields in chunk_signals(chunk, self.channels):
                self.rec.write_signal(f"/plux/{stream}", **fields)
        else:
            cols = [chunk.values[p] for p in sorted(self.channels)]
            self.writer.writerows(zip(chunk.timestamps.round(6), chunk.sequence, *cols))

    def close(self, ended: str) -> None:
        if self.rec is not None:
            self.rec.close(ended=ended)
        if self.csv_file is not None:
            self.csv_file.close()


def _show(chunk, channels: dict, elapsed: float, hub) -> None:
    """Show the recording's progress on one terminal row.

    The recording's progress on one terminal row: each channel's last value, samples and losses.
    """
    vals = "  ".join(f"ch{p} {chunk.values[p][-1]:9.4f} {chunk.units[p]}" for p in sorted(channels))
    print(
        f"\r{elapsed:7.1f} s  {vals}  samples {hub.total_samples:,}  lost {hub.total_gaps}",
        end="",
        file=sys.stderr,
        flush=True,
    )


def run_record(args) -> int:
    """Return the ``hdtfusion plux record`` command."""
    channels = dict(parse_channel(c) for c in (args.channel or ["1:eda"]))
    outputs: list[SafeOutput] = []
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
            force=args.force,
            outputs=outputs,
        )
    except KeyboardInterrupt:
        where = locations(outputs)
        if args.duration is None:
            print(f"stopped; the device was stopped and closed. Recorded into {where}", file=sys.stderr)
            return 0
        print(f"interrupted before --duration: kept what was recorded in {where}", file=sys.stderr)
        return 130
    print(f"recorded {counts['samples']:,} samples ({counts['gaps']} lost) into {outputs[0].path}")
    return 0
