"""Commands of the ``hdtfusion`` CLI that use adapters (each imported when its command runs)."""

from __future__ import annotations

import argparse
import math
import sys
from datetime import datetime, timezone

from ..outputs import ended_normally
from .extras import check_extras


def _fmt_time(t: float) -> str:
    if not math.isfinite(t):
        return "-"
    return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]


def positive_int(text: str) -> int:
    """Argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _positive(text: str, what: str) -> float:
    """Parse a finite number > 0, or say that ``text`` is not ``what`` (argparse's error)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected {what} > 0, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """Parse a finite number > 0 (argparse type)."""
    return _positive(text, "a number")


def positive_seconds(text: str) -> float:
    """Return an argparse type: a number of seconds > 0."""
    return _positive(text, "a number of seconds")


def _end_line(path) -> str | None:
    """Return a warning line when a recording did not end complete, or None."""
    from hdtfusion.adapters import mcap_io

    status = mcap_io.recording_status(path)
    if status is None:
        if mcap_io.reader.has_summary(path):
            return None  # a file another tool wrote
        return (
            "warning: this recording has no summary: it was killed or is still being written "
            "(hdtfusion reads it up to its last complete chunk; `hdtfusion recover` can rewrite it)"
        )
    ended = status.get("ended", "")
    if ended == "complete":
        return None
    if ended.startswith("stopped"):
        return f"recording ended: {ended} at {status.get('ended_at', '?')}"
    return f"warning: this recording holds only part of its session: it ended {ended} at {status.get('ended_at', '?')}"


def interrupted_exit(output, out, what: str) -> int:
    """Say where an interrupted job's partial output is; the exit code 130."""
    kept = out.location
    print(
        f"interrupted: {output} was not written"
        + (f"; {what} is in {kept} (its metadata says it was interrupted)" if kept else ""),
        file=sys.stderr,
    )
    return 130


def folder_interrupted(folder) -> int:
    """Say where an interrupted job's partial folder is; return the exit code.

    Say where an interrupted job's partial folder is, and the partial files in it (a recording
    that was being written); the exit code 130.
    """
    from ..outputs import MARK, is_partial

    try:
        done = [p for p in folder.partial.rglob("*") if p.name != MARK]
    except OSError:
        done = [folder.partial]
    if not done:  # interrupted before anything was written: no empty folder left to say so
        folder.discard()
        print(f"interrupted: {folder.path} was not written; nothing was done yet", file=sys.stderr)
        return 130
    print(
        f"interrupted: {folder.path} was not written; what was done is in {folder.partial}",
        file=sys.stderr,
    )

    try:
        left = sorted(p for p in folder.partial.rglob("*") if p.is_file() and is_partial(p.name, p.suffix))
    except OSError:
        left = []
    for p in left:
        print(f"  unfinished: {p} (hdtfusion recover reads an .mcap one)", file=sys.stderr)
    return 130


def cmd_info(args: argparse.Namespace) -> int:
    """Run ``hdtfusion info``."""
    import json

    from hdtfusion.adapters import mcap_io

    infos = sorted(mcap_io.topics(args.recording), key=lambda x: x.topic)
    info = mcap_io.file_info(args.recording)
    if getattr(args, "json", False):
        rows = [
            {"topic": t.topic, "type": t.type, "messages": t.count, "first": t.start, "last": t.end,
             "rate_hz": _rate(t), "hdtfusion": t.understood}
            for t in infos
        ]  # fmt: skip
        print(json.dumps({"file": str(args.recording), **info, "topics": rows}, indent=2, default=str))
        return 0
    width = max([len(t.topic) for t in infos] + [5])
    twidth = max([len(t.type) for t in infos] + [4])
    print(
        f"{'topic':<{width}}  {'type':<{twidth}}  {'messages':>9}  {'rate':>9}  {'first (UTC)':<23}  "
        f"{'last (UTC)':<23}  hdtfusion"
    )
    for t in infos:
        rate = _rate(t)
        print(
            f"{t.topic:<{width}}  {t.type:<{twidth}}  {t.count:>9,}  "
            f"{(f'{rate:.1f} Hz' if math.isfinite(rate) else '-'):>9}  {_fmt_time(t.start):<23}  "
            f"{_fmt_time(t.end):<23}  {t.understood or '-'}"
        )
    starts = [t.start for t in infos if math.isfinite(t.start)]
    ends = [t.end for t in infos if math.isfinite(t.end)]
    if starts:
        print(f"\n{sum(t.count for t in infos):,} messages over {max(ends) - min(starts):.1f} s")
    kinds = ", ".join(f"{n} {k}" for k, n in sorted(info["compression"].items())) or "none"
    if info["summary"]:
        print(
            f"file: {info['size_bytes'] / 1e6:,.1f} MB, {info['chunks']:,} chunks ({kinds}), "
            f"{info['uncompressed_bytes'] / 1e6:,.1f} MB of messages"
        )
    else:  # its chunks are counted in the summary it does not have (the warning below says why)
        print(f"file: {info['size_bytes'] / 1e6:,.1f} MB, its chunks not indexed")
    rec = info["recording"]
    if rec:
        print(f"recorded by {rec.get('library', '?')}: started {rec.get('started_at', '?')}, "
              f"ended {rec.get('ended_at', '?')} ({rec.get('ended', '?')})")  # fmt: skip
    line = _end_line(args.recording)
    if line:
        print(line)
    return 0


def _rate(t) -> float:
    """Return a topic's mean message rate (Hz), NaN when its time range is unknown or empty."""
    span = t.end - t.start
    return (t.count - 1) / span if t.count > 1 and math.isfinite(span) and span > 0 else math.nan


def cmd_align(args: argparse.Namespace) -> int:
    """Run ``hdtfusion align``."""
    import hdtfusion as hf

    from .align_job import align_recording

    check_extras(mcap=True)
    config, operators, static = _align_config(args.config)
    if operators and args.moving_topic:
        raise hf.ConfigError("name the suits once: --moving-topic or an operators: section", key="operators",
                             path=args.config)  # fmt: skip

    def job(partial):
        print(f"aligner: {config.describe()}")  # once the output is known to be free
        return align_recording(
            args.recording,
            partial,
            config,
            reference_topic=args.reference_topic,
            moving_topic=args.moving_topic,
            batch=not args.streaming,
            progress=not args.quiet,
            markers=not args.no_markers,
            replace=args.force,
            strict=args.strict,
            operators=operators,
            static_transforms=static,
        )

    summary, code = _into_output(args, job, "the part aligned so far", inputs=[args.recording, args.config])
    if code is not None:
        return code
    for suit in summary.suits.values() or [summary]:
        _print_alignment(suit)
    if summary.suits:
        n = len(summary.suits)
        took = f"{summary.bystanders:,} bodies no suit took (bystanders, and bodies refused at a step)"
        print(f"{n} suits in one cell; {took}")
    print(f"wrote {args.output} ({summary.messages_written:,} messages)")
    return 0


def _align_config(path: str | None):
    """Return what ``align --config`` says: the aligner's configuration, the operators, the static transforms.

    Beside the aligner's keys the file may hold an ``operators:`` section (the suits of a cell) and a
    ``static_transforms:`` list (for example a second camera's place, from ``calibrate cameras``).
    """
    import hdtfusion as hf
    from hdtfusion.config import load_yaml
    from hdtfusion.frames import read_static_transforms

    if not path:
        return hf.AlignerConfig(), (), []
    data = load_yaml(path, "configuration")
    operators: tuple = ()
    static: list = []
    if isinstance(data, dict) and ("operators" in data or "static_transforms" in data):
        data = dict(data)
        operators = hf.read_operators(data.pop("operators", None), path=str(path))
        if "static_transforms" in data:
            static = read_static_transforms(data.pop("static_transforms"), path=str(path))
    return hf.AlignerConfig.from_dict(data, path=str(path)), operators, static


def _print_alignment(summary) -> None:
    """Print one suit's alignment: its steps, skips, final transform and drift."""
    whose = f" ({summary.operator})" if summary.operator else ""
    print(f"aligned {summary.moving_topic}{whose} to {summary.reference_topic}: {summary.steps:,} steps")
    for reason, n in sorted(summary.skipped.items(), key=lambda kv: -kv[1]):
        print(f"  skipped {n:,}: {reason}")
    T = summary.final_transform
    if T is not None:
        q = ", ".join(f"{v:.5f}" for v in T.quat_xyzw)
        t = ", ".join(f"{v:.4f}" for v in T.translation)
        print(f"final T_{summary.reference_root}_{summary.moving_root}: translation [{t}] m, quat_xyzw [{q}]")
    print(
        f"drift estimate: {summary.drift_translation_mm_s:.3f} mm/s, {summary.drift_rotation_mrad_s:.4f} mrad/s "
        "(Theil-Sen fit of the distance from the median early estimate)"
    )


def _into_output(args: argparse.Namespace, job, kept: str, inputs: list):
    """Run ``job(partial_path)`` into ``args.output`` (written under the partial name, renamed when complete).

    ``(result, None)``, or ``(None, 130)`` after Ctrl-C, saying what was kept. An output that is one
    of ``inputs`` is refused, ``--force`` or not.
    """
    from ..outputs import SafeOutput

    out = SafeOutput(args.output, force=args.force, inputs=inputs)
    try:
        with out:
            return job(out.partial), None
    except KeyboardInterrupt:
        return None, interrupted_exit(args.output, out, kept)


def cmd_recover(args: argparse.Namespace) -> int:
    """Run ``hdtfusion recover``."""
    from hdtfusion.adapters import mcap_io

    check_extras(mcap=True)
    n, code = _into_output(
        args,
        lambda p: mcap_io.recover(args.recording, p, progress=not args.quiet),
        "the part copied",
        inputs=[args.recording],
    )
    if code is not None:
        return code
    print(f"recovered {n:,} messages into {args.output}")
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    """Run ``hdtfusion convert``."""
    from hdtfusion.adapters import xdf

    check_extras(mcap=True)
    recording = xdf.read_xdf(args.recording)  # a bad file is refused before any output exists
    job = lambda p: xdf.convert(recording, p, progress=not args.quiet)  # noqa: E731
    counts, code = _into_output(args, job, "the streams converted", inputs=[args.recording])
    if code is not None:
        return code
    clock = (
        f"stamps in Unix time (recorder clock + {recording.unix_offset_s:.3f} s)"
        if recording.unix_offset_s is not None
        else "stamps on the recorder's LSL clock (no stream says how it maps to Unix time)"
    )
    skipped = [s.name for s in recording.streams if not s.is_numeric]
    print(f"{len(recording.streams)} streams; {clock}")
    for topic, n in counts.items():
        print(f"  {topic}: {n:,} messages")
    if skipped:
        print(f"  not converted (strings): {', '.join(skipped)}")
    print(f"wrote {args.output}")
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    """Run ``hdtfusion batch``."""
    from pathlib import Path

    import hdtfusion as hf

    from ..outputs import SafeFolder
    from .batch_runner import load_security, run_batch

    out = Path(args.output)
    if args.security and not args.scheduler:
        raise hf.ConfigError("--security is for --scheduler; the local cluster makes its own credentials")
    security = load_security(args.security) if args.security else None
    config = hf.AlignerConfig.from_yaml(args.config).to_dict() if args.config else None
    cell = hf.workcell.Workcell.from_yaml(Path(args.workcell)) if args.workcell else None
    inputs = [args.folder, args.config, args.workcell, args.security]
    folder = SafeFolder(out, force=args.force, inputs=inputs)  # written whole under OUT.partial/, renamed when complete
    try:
        with folder:
            rows = run_batch(
                args.folder,
                folder.partial.resolve(),
                scheduler=args.scheduler,
                workers=args.workers,
                config=config,
                wellbeing=not args.no_wellbeing,
                progress=not args.quiet,
                workcell=cell,
                timeout_s=args.timeout,
                security=security,
            )
    except KeyboardInterrupt:
        return folder_interrupted(folder)
    for r in rows:
        if r["ok"]:
            print(
                f"{Path(r['path']).name}: {r['aligned_steps']:,} of {r['steps']:,} steps aligned, residual "
                f"{100 * r['residual_median_m']:.1f} cm, drift {r['drift_translation_mm_s']:.3f} mm/s "
                f"{r['drift_rotation_mrad_s']:.4f} mrad/s"
            )
        else:
            print(f"{Path(r['path']).name}: FAILED: {r['error']}")
        if r.get("warnings"):  # one line, not the worker's raw warning lines
            print(f"  warning: {r['warnings'].split(' | ')[0]}")
    failed = sum(not r["ok"] for r in rows)
    zones = f", zones: {out / 'zones.parquet'}" if cell is not None else ""
    print(f"{len(rows) - failed} of {len(rows)} recordings done; summary: {out / 'summary.parquet'}{zones}")
    return 1 if failed else 0  # a recording that failed is a failure of the batch, said in its row


def cmd_wellbeing(args: argparse.Namespace) -> int:
    """Run ``hdtfusion wellbeing``."""
    from pathlib import Path

    from ..outputs import SafeFolder
    from .wellbeing import score_recording, write_wellbeing

    check_extras(plots=not args.no_plots)
    _check_heart(args)
    out = Path(args.output)
    cell = None
    if args.workcell:
        from ..workcell import Workcell

        cell = Workcell.from_yaml(Path(args.workcell))  # a mistake in the file is told before the work
    # checked before the work (never an input, nor above one), written whole, renamed when complete
    folder = SafeFolder(out, force=args.force, inputs=[args.recording, args.workcell])
    operators = _wellbeing_operators(args, cell)
    if operators:
        return _wellbeing_of_cell(args, folder, operators, cell)
    try:
        with folder:
            heart = {"hr_rest": args.hr_rest, "hr_max": args.hr_max, "age": args.age}
            result, physiology, why = score_recording(
                args.recording, moving_topic=args.moving_topic, step_s=args.step, progress=not args.quiet, heart=heart
            )
            if result is None:
                print(f"no ergonomics: {why}", file=sys.stderr)
            zones = None
            if cell is not None:
                from .workcell_report import workcell_of_recording

                zones = workcell_of_recording(
                    args.recording,
                    cell,
                    work_dir=folder.partial,
                    ergonomics=result,
                    physiology=physiology,
                    progress=not args.quiet,
                )
            written = write_wellbeing(
                result,
                folder.partial,
                source=str(args.recording),
                plots=not args.no_plots,
                physiology=physiology,
                workcell=zones,
            )
    except KeyboardInterrupt:
        return folder_interrupted(folder)
    files = [out / f.relative_to(folder.partial) for f in written]
    said = _wellbeing_said(result, physiology)
    if zones is not None:
        occ = zones.occupancy
        said.append(f"{len(occ.visits)} visits to {len(zones.workcell.zones)} zones, {len(occ.intrusions)} intrusions")
        print(f"floor extent of the pelvis track: {zones.extent}", file=sys.stderr)  # to measure the polygons
    print("; ".join(said) + "; wrote " + ", ".join(str(f) for f in files))
    return 0


def _wellbeing_said(result, physiology) -> list[str]:
    """Return the one-line summary's parts: the ergonomics, the HRV, the EDA."""
    from .wellbeing import high_share

    said = []
    if result is not None:
        high = 100 * high_share(result.rula.action_level, result.stamps)
        said.append(
            f"{len(result.stamps):,} frames of {result.topic}: RULA action level 3 or 4 {high:.1f} % of the scored time"
        )
    if physiology.hrv is not None and "time" in physiology.hrv_whole:
        t = physiology.hrv_whole["time"]
        said.append(f"HRV: mean HR {t.mean_hr_bpm:.0f} bpm, RMSSD {t.rmssd_ms:.0f} ms")
    if physiology.eda is not None:
        said.append(f"EDA: {physiology.eda_whole['scr_count']} SCRs")
    return said


def _wellbeing_operators(args: argparse.Namespace, cell) -> tuple:
    """Return the operators of a cell recording that ``wellbeing`` reports one by one (none: one report)."""
    import hdtfusion as hf
    from hdtfusion.adapters import mcap_io

    if args.operators:
        from hdtfusion.config import load_yaml

        data = load_yaml(args.operators, "operators")
        section = data.get("operators") if isinstance(data, dict) else None
        if section is None:
            raise hf.ConfigError("missing key", key="operators", path=str(args.operators))
        operators = hf.read_operators(section, path=str(args.operators))
    elif args.moving_topic:
        return ()
    else:
        operators = mcap_io.read_operators(args.recording)
    return operators if len(operators) > 1 or args.operators else ()


def _wellbeing_of_cell(args: argparse.Namespace, folder, operators: tuple, cell=None) -> int:
    """Write one well-being report per operator of a cell (a folder each), and an index of them.

    With a workcell, each operator's zones come from their own aligned skeleton (the recording's,
    or one alignment of the whole cell made into the output folder).
    """
    from .wellbeing import score_recording, write_wellbeing

    heart = {"hr_rest": args.hr_rest, "hr_max": args.hr_max, "age": args.age}
    index = ["# Well-being reports", "", f"Recording: `{args.recording}`; one report per operator.", ""]
    said = []
    try:
        with folder:
            for op in operators:
                slug = op.slug
                kinds = op.sensor_topics()
                result, physiology, why = score_recording(
                    args.recording, moving_topic=op.inertial, step_s=args.step, progress=not args.quiet,
                    heart=heart, kinds=kinds,
                )  # fmt: skip
                if result is None:
                    print(f"{op.name}: no ergonomics: {why}", file=sys.stderr)
                zones = None
                if cell is not None:
                    from .workcell_report import workcell_of_recording

                    zones = workcell_of_recording(
                        args.recording, cell, work_dir=folder.partial, ergonomics=result, physiology=physiology,
                        progress=not args.quiet, operator=op, operators=operators,
                    )  # fmt: skip
                write_wellbeing(result, folder.partial / slug, source=f"{args.recording} ({op.name})",
                                plots=not args.no_plots, physiology=physiology, workcell=zones)  # fmt: skip
                index.append(f"- [{op.name}]({slug}/report.md): suit `{op.inertial}`, " + (
                    ", ".join(f"{k} `{v}`" for k, v in kinds.items()) or "no physiological stream"))  # fmt: skip
                parts = _wellbeing_said(result, physiology)
                if zones is not None:
                    occ = zones.occupancy
                    parts.append(f"{len(occ.visits)} visits, {len(occ.intrusions)} intrusions")
                said.append(f"{op.name}: " + ("; ".join(parts) or "nothing to report"))
            (folder.partial / "report.md").write_text("\n".join(index) + "\n")
    except KeyboardInterrupt:
        return folder_interrupted(folder)
    print("\n".join(said))
    print(f"wrote {len(operators)} reports into {args.output} (index: {args.output}/report.md)")
    return 0


def _check_heart(args: argparse.Namespace) -> None:
    """Refuse, before any work, heart rates the relative heart rate cannot take (as it would after it)."""
    from ..physio.workload import heart_rate_ends

    heart_rate_ends(hr_rest=args.hr_rest, hr_max=args.hr_max, age=args.age)


def cmd_polar(args: argparse.Namespace) -> int:
    """Run ``hdtfusion polar``."""
    from hdtfusion.adapters.polar_h10 import record

    if args.polar_command == "scan":
        return record.run_scan(args)
    return record.run_record(args)


def cmd_plux(args: argparse.Namespace) -> int:
    """Run ``hdtfusion plux``."""
    from hdtfusion.adapters.plux import record

    return record.run_record(args)


def cmd_live(args: argparse.Namespace) -> int:
    """Run ``hdtfusion live``."""
    from . import live

    session = live.run(args.config, duration=args.duration, output=args.output, force=args.force)
    unwaited = f"; {session.unwaited:,} reference skeletons did not wait for the inertial stream"
    print(
        f"{session.steps:,} alignment steps; streams: "
        + ", ".join(
            f"{k} {v.count:,}"
            + (f" ({v.restarts} restarts)" if v.restarts else "")
            + (f" ({v.skipped} items skipped: {v.error})" if v.skipped else "")
            + (f" ({v.outliers} stamps out of line dropped)" if v.outliers else "")
            + (f" ({v.dropped} messages dropped: they came faster than the session took them)" if v.dropped else "")
            + (f" ({v.lag:.1f} s behind its schedule at the end: the session could not keep up)" if v.lag > 0.5 else "")
            for k, v in sorted(session.stats.items())
            if v.count or v.restarts or v.skipped or v.outliers
        )
        + (unwaited if session.unwaited else "")
    )
    ended = session.ended or "failed"
    rec = session.recording
    if rec is not None:
        print(f"recording: {rec.location or 'nothing'} (ended: {ended})")
    if ended.startswith("interrupted"):
        print("interrupted before the session's duration: the recording keeps its partial name", file=sys.stderr)
        return 130
    return 0 if ended_normally(ended) else 1


def add_commands(sub) -> None:
    """Register the adapter commands on the CLI's sub-parser, one function each."""
    _add_live(sub)
    _add_plux(sub)
    _add_polar(sub)
    _add_info(sub)
    _add_wellbeing(sub)
    _add_batch(sub)
    _add_convert(sub)
    _add_recover(sub)
    _add_align(sub)
    from .calibrate import add_calibrate

    add_calibrate(sub)


def _add_live(sub) -> None:
    """``hdtfusion live``: its parser."""
    lv = sub.add_parser(
        "live",
        help="run a live session: sources, alignment and recording together",
        description="Start the sources of a session file (simulator, MCAP replay, Xsens MVN network "
        "stream, a body tracker on LSL, Polar H10, biosignalsplux), align the two skeleton streams as "
        "they arrive, record everything into one MCAP file, share the streams on LSL outlets and a "
        "Foxglove server on 127.0.0.1 when asked, and show a status line. A mistake in the file is "
        "refused before anything starts; Ctrl-C stops every device and closes the file. See "
        "docs/live.md and examples/live_session.yaml for the file layout.",
    )
    lv.add_argument("--config", required=True, metavar="session.yaml")
    lv.add_argument(
        "--duration", type=positive_seconds, metavar="S", help="stop after S seconds (default: the file's, or Ctrl-C)"
    )
    lv.add_argument("-o", "--output", metavar="OUT.mcap", help="record here (overrides session.output)")
    lv.add_argument("--force", action="store_true", help="replace an existing recording when the session ends")
    lv.set_defaults(func=cmd_live)


def _add_plux(sub) -> None:
    """``hdtfusion plux``: its parser."""
    plux = sub.add_parser(
        "plux",
        help="PLUX biosignalsplux hub: record EDA/ECG/analog channels",
        description="Record a biosignalsplux hub through PLUX's own Python API (get it from "
        "PLUX's python-samples repository and pass its folder with --plux-api).",
    )
    xsub = plux.add_subparsers(dest="plux_command", metavar="SUBCOMMAND", required=True)
    xr = xsub.add_parser("record", help="record channels to MCAP (or CSV)")
    xr.add_argument("address", help="device address, e.g. BTH00:07:80:4D:2E:76")
    xr.add_argument(
        "--channel",
        action="append",
        metavar="PORT:SENSOR",
        help="a channel and its sensor (eda, ecg or adc), repeatable (default 1:eda)",
    )
    xr.add_argument("--rate", type=int, default=1000, metavar="HZ", help="sampling rate (default 1000)")
    xr.add_argument("--resolution", type=int, default=16, choices=(8, 16), help="bits per sample (default 16)")
    xr.add_argument("--duration", type=positive_seconds, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    xr.add_argument("--force", action="store_true", help="replace an existing output")
    xr.add_argument("--plux-api", metavar="DIR", help="folder holding PLUX's 'plux' module (or $HDTFUSION_PLUX_API)")
    xr.add_argument("-o", "--output", required=True, metavar="REC.mcap", help=".mcap (with [mcap]) or CSV")
    xr.add_argument("-q", "--quiet", action="store_true", help="no live line")
    plux.set_defaults(func=cmd_plux)


def _add_polar(sub) -> None:
    """``hdtfusion polar``: its parser."""
    polar = sub.add_parser(
        "polar",
        help="Polar H10 chest strap: scan, record ECG/ACC/HR (needs the [ble] extra)",
        description="Find Polar H10 straps and record their ECG (130 Hz, µV), accelerometer (mG) "
        "and heart rate/RR intervals. Pair the strap through the operating system first.",
    )
    psub = polar.add_subparsers(dest="polar_command", metavar="SUBCOMMAND", required=True)
    ps = psub.add_parser("scan", help="list the H10 straps in range")
    ps.add_argument("--timeout", type=float, default=8.0, metavar="S", help="seconds to scan (default 8)")
    pr = psub.add_parser(
        "record",
        help="record a strap to MCAP (or CSV)",
        description="Record a strap until --duration or Ctrl-C (which stops the strap's streams "
        "and closes the file). With no stream option, ECG and HR are recorded.",
    )
    pr.add_argument("address", help="Bluetooth address or advertised name (e.g. 'Polar H10 1A2B3C4D')")
    pr.add_argument("--ecg", action="store_true", help="ECG at 130 Hz")
    pr.add_argument("--acc", type=int, choices=(25, 50, 100, 200), metavar="RATE", help="accelerometer at RATE Hz")
    pr.add_argument("--hr", action="store_true", help="heart rate and RR intervals")
    pr.add_argument("--duration", type=positive_seconds, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    pr.add_argument("--force", action="store_true", help="replace existing outputs")
    pr.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="REC.mcap",
        help="an .mcap file (with the [mcap] extra), otherwise CSV files named after it",
    )
    polar.set_defaults(func=cmd_polar)


def _add_info(sub) -> None:
    """``hdtfusion info``: its parser."""
    info = sub.add_parser(
        "info",
        help="list the topics of an MCAP recording and what hdtfusion reads",
        description="Topics, message types, counts, rates and time ranges of an MCAP recording with "
        "ROS 2 messages, which of them hdtfusion understands, the file's size, chunks and compression, "
        "and how hdtfusion's recording ended (needs the [mcap] extra).",
    )
    info.add_argument("recording", metavar="REC.mcap")
    info.add_argument("--json", action="store_true", help="print it all as one JSON object")
    info.set_defaults(func=cmd_info)


def _add_wellbeing(sub) -> None:
    """``hdtfusion wellbeing``: its parser."""
    wb = sub.add_parser(
        "wellbeing",
        help="well-being indicators of a recording: RULA, REBA, ISO 11226 zones, HRV, EDA, a report",
        description="Compute joint angles, RULA and REBA scores and ISO 11226 posture zones for every inertial "
        "(Xsens MVN) skeleton of REC.mcap, and write DIR/report.md (time in each level, zones, angles, figures) "
        "and DIR/indicators.csv (one row per step: the worst scores and the median angles). When the recording "
        "has RR intervals, an ECG or skin conductance (Polar H10, PLUX), the report also gives heart-rate "
        "variability and electrodermal activity, with DIR/hrv.csv and DIR/eda.csv (60 s windows every 5 s). "
        "See docs/ergonomics.md and docs/physiology.md for the definitions and what is assumed.",
    )
    wb.add_argument("recording", metavar="REC.mcap")
    wb.add_argument("-o", "--output", required=True, metavar="DIR")
    wb.add_argument("--moving-topic", metavar="T", help="the inertial skeleton topic (guessed when not given)")
    wb.add_argument(
        "--operators",
        metavar="YAML",
        help="a file with an operators: section (name, inertial, ecg, rr, eda of each): one report per operator, "
        "each with their own suit and sensors (default: the operators the recording names, if several)",
    )
    wb.add_argument("--step", type=positive_seconds, default=1.0, metavar="S", help="seconds per table row (1)")
    wb.add_argument("--no-plots", action="store_true", help="skip the figures")
    wb.add_argument(
        "--hr-rest",
        type=positive_float,
        metavar="BPM",
        help="resting heart rate for the relative heart rate (default: the lowest 5-minute median of the recording)",
    )
    wb.add_argument(
        "--hr-max", type=positive_float, metavar="BPM", help="maximal heart rate for the relative heart rate (%%HRR)"
    )
    wb.add_argument(
        "--age", type=positive_float, metavar="YEARS", help="age, for the maximal heart rate 208 - 0.7 x age (Tanaka)"
    )
    wb.add_argument(
        "--workcell",
        metavar="YAML",
        help="the workcell's zones (a 'workcell:' mapping or a session file holding one, docs/workcell.md): adds "
        "the indicators per zone (zones.csv), the visits, the intrusions and a floor plan; needs the aligned "
        "skeleton of `hdtfusion align` (a recording without one is aligned first, into DIR/aligned.mcap)",
    )
    wb.add_argument(
        "--force", action="store_true", help="replace an existing, non-empty DIR (once the new one is complete)"
    )
    wb.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    wb.set_defaults(func=cmd_wellbeing)


def _add_batch(sub) -> None:
    """``hdtfusion batch``: its parser."""
    bt = sub.add_parser(
        "batch",
        help="align (and score) every recording of a folder on Dask; a Parquet summary",
        description="Align every *.mcap of FOLDER (each as `hdtfusion align` would, into OUT/<name>/aligned.mcap) "
        "and, unless --no-wellbeing, write its well-being report (OUT/<name>/wellbeing/), on a dask.distributed "
        "cluster: a local one of --workers processes on 127.0.0.1, or the scheduler at --scheduler. "
        "OUT/summary.parquet has one row per recording: path, duration, steps, skipped by reason, flips, "
        "median residual, drift (the numbers `hdtfusion align` prints) and the indicator summaries. A recording "
        "that fails is reported in its row and does not stop the others. Extras: batch, mcap.",
    )
    bt.add_argument("folder", metavar="FOLDER")
    bt.add_argument("-o", "--output", required=True, metavar="OUT")
    bt.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (tls://host:8786)")
    bt.add_argument(
        "--security",
        metavar="FILE",
        help="Dask's TLS settings for --scheduler (YAML: tls_ca_file, tls_client_cert, tls_client_key)",
    )
    bt.add_argument(
        "--timeout",
        type=positive_seconds,
        metavar="S",
        help="each recording's time limit once a worker starts it (default: 60 s plus half its duration); "
        "a recording over it is stopped and reported in its row",
    )
    bt.add_argument("--workers", type=positive_int, default=2, metavar="N", help="local worker processes (2)")
    bt.add_argument("--config", metavar="YAML", help="aligner configuration (the lab default when not given)")
    bt.add_argument("--no-wellbeing", action="store_true", help="align only")
    bt.add_argument(
        "--workcell",
        metavar="YAML",
        help="the workcell's zones (docs/workcell.md): each report gets its zones, and OUT/zones.parquet one row "
        "per recording and zone",
    )
    bt.add_argument(
        "--force", action="store_true", help="replace an existing, non-empty OUT (once the new one is complete)"
    )
    bt.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    bt.set_defaults(func=cmd_batch)


def _add_convert(sub) -> None:
    """``hdtfusion convert``: its parser."""
    cv = sub.add_parser(
        "convert",
        help="convert a LabRecorder XDF file into an MCAP recording",
        description="Read IN.xdf (pyxdf: clocks synchronised, regular streams de-jittered) and write OUT.mcap: MoCap "
        "streams with PositionX/Y/Z channels of Azure Kinect or Xsens MVN joints (units m, cm or mm) as skeleton "
        "topics, other numeric streams as SignalChunk topics (hdtfusion's own LSL streams back on their topics, "
        "/polar_h10/ecg, ...; others on /xdf/<name>). When a stream carries hdtfusion's unix_minus_lsl_clock_s, "
        "every stamp is mapped to Unix time. The result goes through `hdtfusion align` and `hdtfusion wellbeing`. "
        "Extras: xdf, mcap.",
    )
    _file_to_file(cv, "IN.xdf", cmd_convert)


def _add_recover(sub) -> None:
    """``hdtfusion recover``: its parser."""
    rc = sub.add_parser(
        "recover",
        help="rewrite a recording that was not closed (killed) as a whole MCAP file",
        description="Copy every message a killed or cut-short recording still holds (up to its last complete "
        "record; chunks with a bad CRC are skipped with a warning) into OUT.mcap, with a summary, indexes and a "
        "footer, so that every MCAP tool opens it. Its metadata says it was recovered.",
    )
    _file_to_file(rc, "IN.mcap", cmd_recover)


def _add_align(sub) -> None:
    """``hdtfusion align``: its parser."""
    align = sub.add_parser(
        "align",
        help="align the inertial skeleton of a recording to the markerless one",
        description="Read the markerless (reference) and inertial (moving) skeleton streams of REC.mcap, run the "
        "aligner, and write OUT.mcap: every original message plus /tf (reference root <- inertial root), "
        "/hdtfusion/aligned_skeleton, /hdtfusion/alignment (per-step diagnostics) and /hdtfusion/aligned_markers "
        "(for Foxglove's 3D view). Topics are guessed from their joints when not given.",
    )
    align.add_argument("recording", metavar="REC.mcap")
    align.add_argument("-o", "--output", required=True, metavar="OUT.mcap")
    align.add_argument(
        "--config",
        metavar="YAML",
        help="aligner configuration; keys it omits keep the lab default (AlignerConfig()). An operators: section "
        "(name, inertial, ecg, rr, eda of each) names the suits of a cell (default: the operators the recording "
        "names, else every inertial skeleton topic)",
    )
    align.add_argument(
        "--reference-topic",
        metavar="T",
        action="append",
        help="markerless skeleton topic; repeat it for several cameras, each placed in the first one's frame by "
        "/tf_static or the --config file's static_transforms (every camera's fits feed one estimate)",
    )
    align.add_argument(
        "--moving-topic",
        metavar="T",
        action="append",
        help="inertial skeleton topic; repeat it for the suits of several operators, each aligned to the one "
        "camera with its own /tf (default: every inertial skeleton topic of REC.mcap)",
    )
    align.add_argument(
        "--streaming",
        action="store_true",
        help="feed the aligner frame by frame, as a live session does (default: the whole recording at once, "
        "the same steps, faster)",
    )
    align.add_argument("--batch", action="store_true", help=argparse.SUPPRESS)  # the default since 0.2
    align.add_argument("--no-markers", action="store_true", help="do not write the MarkerArray topic")
    align.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    align.add_argument(
        "--strict",
        action="store_true",
        help="fail on a chunk whose CRC does not match (default: warn, naming the chunk, and skip it)",
    )
    align.add_argument(
        "--force",
        action="store_true",
        help="replace an existing OUT.mcap, and replace (never stack) the outputs of an earlier alignment "
        "that REC.mcap holds",
    )
    align.set_defaults(func=cmd_align)


def _file_to_file(parser: argparse.ArgumentParser, source: str, func) -> None:
    """Add the arguments of a command that reads one file and writes one recording."""
    parser.add_argument("recording", metavar=source)
    parser.add_argument("-o", "--output", required=True, metavar="OUT.mcap")
    parser.add_argument("--force", action="store_true", help="replace an existing OUT.mcap")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    parser.set_defaults(func=func)
