"""Record a Polar H10 to MCAP (with the mcap extra) or CSV, with a live line on the terminal."""

from __future__ import annotations

import asyncio
import csv
import sys
import time
from pathlib import Path

from hdtfusion.errors import require
from hdtfusion.outputs import SafeOutput, ended_normally, locations

from .client import Chunk, PolarH10
from .live import chunk_signals

TOPICS = {"ecg": "/polar_h10/ecg", "acc": "/polar_h10/acc", "hr": "/polar_h10/hr", "rr": "/polar_h10/rr"}


CSV_KINDS = ("ecg", "acc", "hr", "gaps")


class _CsvSink:
    """One CSV per stream (``REC_ecg.csv`` ...).

    Host time, sensor time, values; each file written under its partial name until the recording ends.
    """

    def __init__(self, outputs: dict[str, SafeOutput]) -> None:
        self.outputs = outputs
        self.files: dict[str, tuple] = {}

    def _writer(self, kind: str, header: list[str]):
        if kind not in self.files:
            f = open(self.outputs[kind].partial, "w", newline="")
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

    def close(self, ended: str) -> None:
        for f, _ in self.files.values():
            f.close()


class _McapSink:
    def __init__(self, output: SafeOutput) -> None:
        from hdtfusion.adapters.mcap_io import Recorder

        self.rec = Recorder(output.partial).__enter__()  # SIGTERM ends it like Ctrl-C

    def write(self, c: Chunk) -> None:
        for stream, fields in chunk_signals(c):
            self.rec.write_signal(TOPICS[stream], **fields)

    def close(self, ended: str) -> None:
        self.rec.close(ended=ended)


def _outputs(out: Path, force: bool) -> dict[str, SafeOutput]:
    """Return the files a recording into ``out`` writes: one MCAP, or a CSV per stream."""
    if out.suffix == ".mcap":
        require("zstandard", "mcap", "recording to MCAP (or give a .csv output)")
        return {"mcap": SafeOutput(out, force=force)}
    base = out.with_suffix("")
    return {k: SafeOutput(f"{base}_{k}.csv", force=force) for k in CSV_KINDS}


async def record(
    address: str,
    out,
    *,
    ecg: bool = True,
    acc: int | None = None,
    hr: bool = True,
    duration: float | None = None,
    live: bool = True,
    force: bool = False,
    outputs: list | None = None,
    **client_kw,
) -> dict:
    """Stream a strap into ``out`` until ``duration`` seconds have passed or the task is cancelled (Ctrl-C).

    Returns the sample counts.

    ``out`` ending in ``.mcap`` is one MCAP recording (extra ``mcap``); any other name gives one CSV
    per stream (``<out stem>_ecg.csv``, ``_acc``, ``_hr``, ``_gaps``). An existing output is refused
    unless ``force``; the strap is connected before any file is opened, and the files are written
    under partial names (:class:`~hdtfusion.outputs.SafeOutput`). They get their own names when the
    recording is complete: ``duration`` reached, or, with no ``duration``, stopped by cancellation
    (Ctrl-C is then the way to end it). Cancelled before ``duration``, or failed, they keep their
    partial names. ``outputs``, if given, receives the :class:`SafeOutput` objects, so a caller can
    tell where the files went however the recording ended. An MCAP recording says how it ended in
    its metadata.
    """
    out = Path(out)
    outs = _outputs(out, force)
    if outputs is not None:
        outputs.extend(outs.values())
    t0 = time.monotonic()
    last_line = 0.0
    last_hr = float("nan")
    sink = None
    ended = "complete"
    try:
        async with PolarH10(address, ecg=ecg, acc=acc, hr=hr, **client_kw) as strap:
            sink = _McapSink(outs["mcap"]) if "mcap" in outs else _CsvSink(outs)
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
    except (asyncio.CancelledError, KeyboardInterrupt):
        ended = "stopped by the user" if duration is None else "interrupted"
        raise
    except BaseException as exc:
        ended = f"failed: {type(exc).__name__}: {exc}"
        raise
    finally:
        if sink is not None:
            sink.close(ended)
        for o in outs.values():
            o.finish(ended_normally(ended))
        if live:
            print(file=sys.stderr)
    return counts


def run_record(args) -> int:
    """Return the ``hdtfusion polar record`` command."""
    outputs: list[SafeOutput] = []
    try:
        counts = asyncio.run(
            record(
                args.address,
                args.output,
                ecg=args.ecg or not (args.acc or args.hr),
                acc=args.acc,
                hr=args.hr or not (args.ecg or args.acc),
                duration=args.duration,
                force=args.force,
                outputs=outputs,
            )
        )
    except KeyboardInterrupt:
        where = locations(outputs)
        if args.duration is None:
            print(f"stopped; the strap was told to stop streaming. Recorded into {where}", file=sys.stderr)
            return 0
        print(
            f"interrupted before --duration: kept what was recorded in {where}",
            file=sys.stderr,
        )
        return 130
    print(
        f"recorded {counts['ecg']:,} ECG and {counts['acc']:,} ACC samples, {counts['hr']:,} HR readings "
        f"into {locations(outputs)}"
    )
    return 0


def run_scan(args) -> int:
    """Return the ``hdtfusion polar scan`` command."""
    from .client import scan

    found = asyncio.run(scan(args.timeout))
    if not found:
        print("no Polar H10 found: wear the strap (it sleeps off the body) and keep it within a few metres")
        return 1
    for address, name, rssi in found:
        print(f"{address}  {name}  RSSI {rssi if rssi is not None else '?'} dBm")
    return 0
