"""``hdtfusion calibrate``: set up a cell's static transforms without ROS.

``calibrate cameras`` finds the static transform between two body trackers from the person both
see (:func:`hdtfusion.calibration.static_transform`) and writes it as the ``static_transforms``
entry a session file takes.
"""

from __future__ import annotations

import argparse

from .extras import check_extras

__all__ = ["add_calibrate", "cmd_calibrate_cameras", "static_yaml"]


def add_calibrate(sub) -> None:
    """Register ``hdtfusion calibrate`` and its sub-commands on the CLI's sub-parser.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The CLI's sub-parsers.
    """
    cal = sub.add_parser(
        "calibrate",
        help="find a cell's static transforms (between two body trackers)",
        description="Set up a cell without ROS. `calibrate cameras` finds the static transform "
        "between two body trackers from the person both see, with the aligner's own fit, cluster "
        "buffer and mean, and writes it in the form a session file's static_transforms take.",
    )
    what = cal.add_subparsers(dest="what", required=True, metavar="{cameras}")
    cams = what.add_parser(
        "cameras",
        help="the static transform between two body trackers, from the person both see",
        description="Fit the moving tracker's skeletons to the reference tracker's, frame pair by "
        "frame pair (every joint both know), keep the fits that agree (the cluster buffer) and "
        "average them. Refused when the two saw the person together for less than --min-overlap "
        "seconds or when the fits disagree. Prints the transform, its standard error over "
        "one-second blocks, and the frames used.",
    )
    cams.add_argument("recording", metavar="REC.mcap", help="a recording holding both trackers' skeleton topics")
    cams.add_argument("--reference", required=True, metavar="TOPIC", help="the reference tracker's skeleton topic")
    cams.add_argument("--moving", required=True, metavar="TOPIC", help="the tracker to place, its skeleton topic")
    cams.add_argument("-o", "--output", required=True, metavar="STATIC.yaml", help="where the transform goes")
    cams.add_argument("--force", action="store_true", help="replace an existing output")
    cams.add_argument(
        "--min-overlap", type=float, default=10.0, metavar="S", help="seconds both must see the person (10)"
    )
    cams.add_argument(
        "--min-confidence", type=float, default=2.0, metavar="C",
        help="leave out joints either tracker gives a lower confidence (default 2: the Azure Kinect's measured joints)",
    )  # fmt: skip
    cams.set_defaults(func=cmd_calibrate_cameras)


def cmd_calibrate_cameras(args: argparse.Namespace) -> int:
    """Run ``hdtfusion calibrate cameras``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code.
    """
    from hdtfusion.adapters import mcap_io

    from ..calibration import static_transform
    from ..outputs import SafeOutput

    check_extras(mcap=True)
    out = SafeOutput(args.output, force=args.force, inputs=[args.recording])
    series = mcap_io.read_streams(args.recording, skeletons=[args.reference, args.moving]).skeletons
    frames = {t: [s.skeleton(k) for k in range(len(s))] for t, s in series.items()}
    cal = static_transform(
        frames[args.reference], frames[args.moving], min_overlap_s=args.min_overlap, min_confidence=args.min_confidence
    )
    parent, child = series[args.reference].frame_id, series[args.moving].frame_id
    with out:
        out.partial.write_text(static_yaml(parent, child, cal))
    q, t = cal.transform.as_quat_tuple(), cal.transform.translation
    print(f"{parent} <- {child}: translation [{t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}] m, rotation (xyzw) "
          f"[{q[0]:.5f}, {q[1]:.5f}, {q[2]:.5f}, {q[3]:.5f}]")  # fmt: skip
    print(
        f"from {cal.inliers:,} of {cal.frames:,} frame pairs over {cal.overlap_s:.0f} s; standard error "
        f"{1000 * cal.translation_se_m:.1f} mm, {cal.rotation_se_deg:.3f} deg; median residual "
        f"{1000 * cal.rms_m:.1f} mm"
    )
    print(f"wrote {args.output}")
    return 0


def static_yaml(parent: str, child: str, cal) -> str:
    """Return the calibration as a session file's ``static_transforms`` entry (YAML text).

    Parameters
    ----------
    parent, child : str
        The frames: the reference tracker's, and the moving tracker's.
    cal : StaticCalibration
        The calibration.

    Returns
    -------
    str
        The YAML.
    """
    import yaml

    q, t = cal.transform.as_quat_tuple(), cal.transform.translation.tolist()
    entry = {"parent": parent, "child": child, "translation": [round(v, 6) for v in t],
             "rotation": [round(v, 8) for v in q]}  # fmt: skip
    head = (
        f"# hdtfusion calibrate cameras: {cal.inliers} of {cal.frames} frame pairs over {cal.overlap_s:.0f} s;\n"
        f"# standard error {1000 * cal.translation_se_m:.1f} mm, {cal.rotation_se_deg:.3f} deg\n"
    )
    return head + yaml.safe_dump({"static_transforms": [entry]}, default_flow_style=None, sort_keys=False)
