"""Record a Polar H10 to MCAP (with the mcap extra) or CSV, with a live line on the terminal."""

from __future__ import annotations

import asyncio
import csv
import sys
import time
from pathlib import Path

from .client import Chunk, PolarH10
from .live import chunk_signals

TOPICS = {"ecg": "/polar_h10/ecg", "acc": "/polar_h10/acc", "hr": "/polar_h10/hr", "rr": "/polar_h10/rr"}


class _CsvSink:
    """One CSV per stream next to ``path`` (``REC_ecg.csv`` ...): host time, sensor time, values."""

    def __init__(self, path: Path) -> None:
        self.base = path.with_suffix("")
        self.files: dict[str, tuple] = {}

    def _writer(self, kind: str, header: list[str]):
        if kind not in self.files:
            f = open(f"{self.base}_{kind}.csv", "w", newline="")
            w = csv.writer(f)
            w.writerow(header)
            self.files[kind] = (f, w)
        return self.files[kind][1]

    def write(self, c: Chunk) -> None:
        if c.kind == "ecg":
            w = self._writer("ecg", ["host_time_s", "sensor_time_ns", "ecg_uV"])
            w.writerows(zip(c.host_stamps.round(6), c.sensor_stamps_ns, c.values))
        elif c.kind == "acc":
            w = self._writer("acc", ["host_time_s", "sensor_time_ns", "x_mG", "y_mG", "z_mG"])
            w.writerows([(t, s, *v) for t, s, v in zip(c.host_stamps.round(6), c.sensor_stamps_ns, c.values)])
        elif c.kind == "hr":
            w = self._writer("hr", ["host_time_s", "heart_rate_bpm", "rr_s"])
            w.writerow([round(float(c.host_stamps[0]), 6), c.values[0], " ".join(f"{r:.4f}" for r in c.rr_s)])
        elif c.kind == "gap":
            w = self._writer("gaps", ["host_time_s", "gap_s"])
            w.writerow([round(float(c.host_stamps[0]), 6), round(c.gap_s, 3)])
        for f, _ in self.files.values():
            f.flush()

    def close(self) -> None:
        for f, _ in self.files.values():
            f.close()


class _McapSink:
    def __init__(self, path: Path) -> None:
        from hdtfusion.adapters.mcap_io import Recorder

        self.rec = Recorder(path).__enter__()

    def write(self, c: Chunk) -> None:
        for stream, fields in chunk_signals(c):
            self.rec.write_signal(TOPICS[stream], **fields)

    def close(self) -> None:
        self.rec.__exit__(None, None, None)


async def record(
    address: str,
    out,
    *,
    ecg: bool = True,
    acc: int | None = None,
    hr: bool = True,
    duration: float | None = None,
    live: bool = True,
    **client_kw,
) -> dict:
    """Stream a strap into ``out`` (``.mcap``: MCAP; anything else: CSV files) until ``duration``
    seconds have passed or the task is cancelled (Ctrl-C). Returns the sample counts."""
    out = Path(out)
    sink = None
    if out.suffix == ".mcap":
        try:
            sink = _McapSink(out)
        except ImportError:
            print("the [mcap] extra is not installed: writing CSV instead", file=sys.stderr)
    if sink is None:
        sink = _CsvSink(out)
    t0 = time.monotonic()
    last_line = 0.0
    last_hr = float("nan")
    try:
        async with PolarH10(address, ecg=ecg, acc=acc, hr=hr, **client_kw) as strap:
            stream = strap.chunks().__aiter__()
            while True:
                remaining = None if duration is None else duration - (time.monotonic() - t0)
                if remaining is not None and remaining <= 0:
                    break
                try:
                    c = await asyncio.wait_for(stream.__anext__(), remaining)
                except (StopAsyncIteration, asyncio.TimeoutError):
                    break
                sink.write(c)
                if c.kind == "hr":
                    last_hr = float(c.values[0])
                now = time.monotonic()
                if live and now - last_line > 0.5:
                    last_line = now
                    n = strap.counts
                    print(
                        f"\r{now - t0:7.1f} s  HR {last_hr:5.0f} bpm  ECG {n['ecg']:>8,}  ACC {n['acc']:>8,}  "
                        f"bad {n['bad_frames']}  reconnects {n['reconnects']}",
                        end="",
                        file=sys.stderr,
                        flush=True,
                    )
            counts = dict(strap.counts)
    finally:
        sink.close()
        if live:
            print(file=sys.stderr)
    return counts


def run_record(args) -> int:
    """The ``hdtfusion polar record`` command."""
    try:
        counts = asyncio.run(
            record(
                args.address,
                args.output,
                ecg=args.ecg or not (args.acc or args.hr),
                acc=args.acc,
                hr=args.hr or not (args.ecg or args.acc),
                duration=args.duration,
            )
        )
    except KeyboardInterrupt:
        print("stopped; the strap was told to stop streaming", file=sys.stderr)
        return 0
    print(
        f"recorded {counts['ecg']:,} ECG and {counts['acc']:,} ACC samples, {counts['hr']:,} HR readings "
        f"into {args.output}"
    )
    return 0


def run_scan(args) -> int:
    """The ``hdtfusion polar scan`` command."""
    from .client import scan

    found = asyncio.run(scan(args.timeout))
    if not found:
        print("no Polar H10 found: wear the strap (it sleeps off the body) and keep it within a few metres")
        return 1
    for address, name, rssi in found:
        print(f"{address}  {name}  RSSI {rssi if rssi is not None else '?'} dBm")
    return 0
