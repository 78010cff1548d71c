"""The ``hdtfusion`` command line.

The CLI is the top layer: it may use the core and the adapters (imported only by the commands that
need them, so a missing extra only affects those).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import warnings
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import HdtfusionError
from . import commands, logs
from .commands import positive_seconds
from .extras import check_extras
from .ros2_commands import add_ros2


def _scenario_from_args(args: argparse.Namespace):
    from .sim import ScenarioConfig

    changes: dict[str, Any] = {}
    fields = {f.name: f for f in dataclasses.fields(ScenarioConfig)}
    for item in args.scenario or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in fields:
            raise HdtfusionError(
                f"--scenario expects KEY=VALUE with KEY one of: {', '.join(sorted(fields))}; got {item!r}"
            )
        default = getattr(ScenarioConfig(), key)
        try:
            if isinstance(default, tuple):
                changes[key] = tuple(float(v) for v in value.split(","))
            else:
                changes[key] = type(default)(float(value)) if isinstance(default, int) else float(value)
        except ValueError:
            raise HdtfusionError(f"--scenario {key}: expected a number, got {value!r}") from None
    if args.duration is not None:
        changes["duration_s"] = args.duration
    if args.seed is not None:
        changes["seed"] = args.seed
    return ScenarioConfig(**changes)


def _aligner_config(args: argparse.Namespace):
    from ..config import AlignerConfig
    from .demo import demo_aligner_config

    if getattr(args, "config", None):
        cfg = AlignerConfig.from_yaml(args.config)
    elif getattr(args, "original", False):
        cfg = AlignerConfig.original()
    else:
        cfg = demo_aligner_config()
    if getattr(args, "min_confidence", None) is not None:
        cfg = cfg.replace(min_confidence=None if args.min_confidence < 0 else args.min_confidence)
    return cfg


def cmd_demo(args: argparse.Namespace) -> int:
    """Run ``hdtfusion demo``."""
    from ..outputs import SafeFolder, SafeOutput
    from .demo import run_demo

    scenario = _scenario_from_args(args)
    config = _aligner_config(args)
    workcell = None
    if args.workcell:
        from ..workcell import Workcell

        workcell = Workcell.from_yaml(Path(args.workcell))
    quiet = args.json
    check_extras(plots=not args.no_plots, mcap=bool(args.mcap))  # before the long part starts
    # every output is checked before the work (an existing one is refused), written whole, renamed when complete
    inputs = [args.workcell, args.config]
    target = SafeOutput(args.mcap, force=args.force, inputs=inputs) if args.mcap else None
    xdf_target = SafeOutput(args.xdf, force=args.force, inputs=inputs) if args.xdf else None
    folder = SafeFolder(args.out, force=args.force, inputs=inputs)
    if not quiet:
        print(f"aligner: {config.describe()}", file=sys.stderr)
    try:
        with folder:
            run = run_demo(
                scenario, config, folder.partial, plots=not args.no_plots, progress=not quiet, workcell=workcell
            )
    except KeyboardInterrupt:
        return commands.folder_interrupted(folder)
    outputs = ((target, args.mcap, False, "info {}"), (xdf_target, args.xdf, True, "convert {} -o session.mcap"))
    for out, path, xdf, hint in outputs:
        if out is not None:
            code = _write_demo_recording(out, path, run.session, quiet, xdf)
            if code:
                return code
            if not quiet:
                print(f"wrote {path} (try: hdtfusion {hint.format(path)})", file=sys.stderr)
    if args.json:
        from .report import jsonable

        print(json.dumps(jsonable(run.metrics), indent=2))
        return 0
    _print_demo_summary(run.metrics)
    print(f"report: {Path(args.out) / 'report.md'}")
    return 0


def _write_demo_recording(target, path: str, session, quiet: bool, xdf: bool) -> int:
    """Return the simulated session as an MCAP or an XDF recording; 0, or the exit code of an interruption."""
    from .sim.record import write_session, write_session_xdf

    try:
        with target:
            if xdf:
                write_session_xdf(target.partial, session)
            else:
                write_session(target.partial, session, progress=not quiet)
    except KeyboardInterrupt:
        return commands.interrupted_exit(path, target, "the part written")
    return 0


def _print_demo_summary(m: dict) -> None:
    """Print the demo's figures on the terminal.

    The demo's figures on the terminal: position and heading errors, drift, zones, timing, targets.
    """
    e = m["error_m"]
    rows = [
        ("raw inertial pelvis error", e["raw_pelvis"], "m"),
        ("aligned pelvis error", e["aligned_pelvis"], "m"),
        ("aligned pelvis, occluded", e["aligned_pelvis_occluded"], "m"),
        ("aligned left wrist error", e["aligned_wrist_left"], "m"),
    ]
    print(f"\n{'':<30}{'p50':>10}{'p95':>10}{'max':>10}")
    for name, s, unit in rows:
        print(f"{name:<30}{s['p50']:>10.3f}{s['p95']:>10.3f}{s['max']:>10.3f}  {unit}")
    h = m["heading_error_deg"]["aligned"]
    print(f"{'heading error':<30}{h['p50']:>10.2f}{h['p95']:>10.2f}{'':>10}  deg")
    d = m["drift"]
    print(
        f"drift rate: {d['translation_rate_mm_s']:.3f} mm/s (simulated {d['simulated_translation_rate_mm_s']:.3f}), "
        f"{d['rotation_rate_mrad_s']:.4f} mrad/s (simulated {d['simulated_rotation_rate_mrad_s']:.4f})"
    )
    w = m["workcell"]
    print(
        f"in the true zone: fused {100 * w['station_accuracy_fused']:.2f} % of frames, the suit registered once "
        f"{100 * w['station_accuracy_inertial_only']:.1f} %, "
        f"the camera alone {100 * w['station_accuracy_markerless']:.1f} %"
    )
    t = m["timing"]
    print(
        f"streaming update {t['align_us']['p50']:.1f} µs median, {t['align_us']['p99']:.1f} µs p99; "
        f"batch {t['pairs_per_s']:,.0f} pairs/s; total {t['total_s']:.1f} s"
    )
    missed = [k for k, ok in m["targets"].items() if not ok]
    default = m["scenario"]["duration_s"] >= 3840 and m["scenario"]["seed"] == 0
    note = "" if default else " (the targets are set for the default run: seed 0, 3840 s)"
    print(("targets: all met" if not missed else f"targets NOT met: {', '.join(missed)}") + note)


def build_parser() -> argparse.ArgumentParser:
    """Build the ``hdtfusion`` argument parser, every command with its help."""
    parser = argparse.ArgumentParser(
        prog="hdtfusion",
        description="Fuse markerless and inertial motion capture (and physiological sensors) into one skeleton "
        "in the global frame. Run 'hdtfusion COMMAND --help' for the options of a command.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    parser.add_argument("--version", action="version", version=f"hdtfusion {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    demo = sub.add_parser(
        "demo",
        help="simulate a walking-worker session, align it and write a report (no hardware)",
        description="Simulate the lab experiment (a worker along four stations, a markerless camera, a drifting "
        "inertial suit), align the inertial skeleton to the camera with the streaming method, compare with the "
        "ground truth, and write metrics.json, report.md and the figures.",
    )
    demo.add_argument(
        "--duration",
        type=positive_seconds,
        default=None,
        metavar="S",
        help="session length in seconds (default 3840: six 10-min cycles)",
    )
    demo.add_argument("--seed", type=int, default=None, metavar="N", help="random seed (default 0)")
    demo.add_argument("--out", default="hdtfusion-demo", metavar="DIR", help="output folder (default ./hdtfusion-demo)")
    demo.add_argument("--no-plots", action="store_true", help="skip the figures")
    demo.add_argument("--json", action="store_true", help="print metrics.json on stdout instead of the summary")
    demo.add_argument(
        "--mcap",
        metavar="FILE",
        help="also write the simulated session (both skeletons, /tf_static, the physiology) as an MCAP "
        "recording with ROS 2 messages, ready for 'hdtfusion align' (needs the [mcap] extra)",
    )
    demo.add_argument(
        "--xdf",
        metavar="FILE",
        help="also write the simulated session as LabRecorder would record hdtfusion's LSL streams of it "
        "(try: hdtfusion convert FILE -o session.mcap)",
    )
    demo.add_argument(
        "--scenario",
        action="append",
        metavar="KEY=VALUE",
        help="set a simulator parameter, e.g. --scenario drift_translation_mm_s=3, --scenario bystanders=2 "
        "(people without a suit crossing the cell), --scenario operators=2 (a second operator with a suit; "
        "each operator is evaluated), --scenario cameras=2 (repeatable; see hdtfusion.app.sim.ScenarioConfig "
        "for all)",
    )
    demo.add_argument(
        "--force", action="store_true", help="replace an existing --out folder and --mcap file (once complete)"
    )
    demo.add_argument(
        "--workcell",
        metavar="YAML",
        help="the workcell's zones in world coordinates, z up (a 'workcell:' mapping, docs/workcell.md); "
        "default: the simulated line's four stations, the cobot's cell and the aisle",
    )
    demo.add_argument(
        "--config",
        metavar="YAML",
        help="aligner configuration (hdtfusion or marker_ids.yaml layout; omitted keys keep the lab default)",
    )
    demo.add_argument("--original", action="store_true", help="use the reference node's settings, defects included")
    demo.add_argument(
        "--min-confidence",
        type=float,
        default=None,
        metavar="C",
        help="drop markerless joints below this confidence (default 2; -1 keeps all)",
    )
    demo.set_defaults(func=cmd_demo)

    commands.add_commands(sub)
    add_ros2(sub)
    return parser


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    # one plain line, without the module path and source line Python adds
    print(f"hdtfusion: warning: {message}", file=file or sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 done, 1 failed, 2 refused input, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logs.setup(args.verbose)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    shown = warnings.showwarning
    warnings.showwarning = _warning_line
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (HdtfusionError, OSError) as exc:
        print(f"hdtfusion {args.command}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = shown


if __name__ == "__main__":
    sys.exit(main())
