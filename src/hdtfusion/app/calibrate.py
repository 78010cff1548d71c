"""``hdtfusion calibrate``: set up a cell's static transforms without ROS.

``calibrate tag`` places a camera in the world an AprilTag defines
(:func:`hdtfusion.adapters.tag.tag_pose`); ``calibrate cameras`` finds the static transform between
two body trackers from the person both see (:func:`hdtfusion.calibration.static_transform`). Both
write the ``static_transforms`` entry a session file takes.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from .extras import check_extras

__all__ = ["add_calibrate", "cmd_calibrate_cameras", "cmd_calibrate_tag", "static_yaml"]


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
    what = cal.add_subparsers(dest="what", required=True, metavar="{cameras,tag}")
    tag = what.add_parser(
        "tag",
        help="world <- camera from an AprilTag seen in one image",
        description="Detect one AprilTag in a camera image, estimate its pose from its four corners "
        "(the planar square's closed form, refined on the reprojection error) and write the camera's "
        "static transform in the world the tag defines (origin at the tag's centre, x right and y up "
        "as printed, z out of its face). Refused in one line when the tag is not found, is found more "
        "than once, is too small in the image, or the image and the intrinsics disagree in size.",
    )
    tag.add_argument("image", metavar="IMAGE", help="the camera's image (PNG, JPEG, ...)")
    tag.add_argument("--camera-info", required=True, metavar="CAM.yaml", help="the ROS camera_info YAML")
    tag.add_argument("--family", default="tag36h11", help="the tag family (default tag36h11)")
    tag.add_argument("--id", type=int, required=True, metavar="N", help="the tag's id")
    tag.add_argument("--size", type=float, required=True, metavar="M", help="the black square's side, metres")
    tag.add_argument("--camera-frame", default="rgb_camera_link", help="the image's frame (default rgb_camera_link)")
    tag.add_argument("--world-frame", default="world", help="the frame the tag defines (default world)")
    tag.add_argument(
        "--tag-pose", type=float, nargs=7, metavar=("X", "Y", "Z", "QX", "QY", "QZ", "QW"),
        help="where the tag lies in the world frame (default: the tag defines it)",
    )  # fmt: skip
    tag.add_argument("-o", "--output", required=True, metavar="STATIC.yaml", help="where the transform goes")
    tag.add_argument("--mcap", metavar="STATIC.mcap", help="also write it as a /tf_static message in an MCAP file")
    tag.add_argument("--force", action="store_true", help="replace existing outputs")
    tag.set_defaults(func=cmd_calibrate_tag)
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
    print(_describe(parent, child, cal.transform))
    print(
        f"from {cal.inliers:,} of {cal.frames:,} frame pairs over {cal.overlap_s:.0f} s; standard error "
        f"{1000 * cal.translation_se_m:.1f} mm, {cal.rotation_se_deg:.3f} deg; median residual "
        f"{1000 * cal.rms_m:.1f} mm"
    )
    print(f"wrote {args.output}")
    return 0


def cmd_calibrate_tag(args: argparse.Namespace) -> int:
    """Run ``hdtfusion calibrate tag``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code.
    """
    from hdtfusion.adapters import tag as T

    from ..errors import require
    from ..outputs import SafeOutput

    require("cv2", "tag", "detecting AprilTags")
    if args.mcap:
        check_extras(mcap=True)
    inputs = [args.image, args.camera_info]
    out = SafeOutput(args.output, force=args.force, inputs=inputs)
    rec = SafeOutput(args.mcap, force=args.force, inputs=[*inputs, args.output]) if args.mcap else None
    world_tag = _tag_in_world(args.tag_pose)
    camera = T.read_camera_info(args.camera_info)
    pose = T.tag_pose(args.image, camera, family=args.family, tag_id=args.id, size_m=args.size)
    world_camera = world_tag @ pose.T_camera_tag.inverse()
    head = (
        f"# hdtfusion calibrate tag: {args.family} {args.id} ({args.size:g} m) in {args.image}; "
        f"reprojection {pose.reprojection_px:.3f} px\n"
    )
    with out:
        out.partial.write_text(head + _entry_yaml(args.world_frame, args.camera_frame, world_camera))
    if rec is not None:
        from hdtfusion.adapters import mcap_io

        with rec, mcap_io.Recorder(rec.partial) as r:
            r.write_transforms([(args.world_frame, args.camera_frame, world_camera)], time.time(), static=True)
    d = float(np.linalg.norm(pose.T_camera_tag.translation))
    print(f"{args.family} {args.id}: {d:.3f} m from the camera, {pose.side_px:.0f} px across; reprojection "
          f"{pose.reprojection_px:.3f} px")  # fmt: skip
    print(_describe(args.world_frame, args.camera_frame, world_camera))
    print(f"wrote {args.output}" + (f" and {args.mcap}" if args.mcap else ""))
    return 0


def _tag_in_world(values: list[float] | None):
    """Return the tag's pose in the world frame (``--tag-pose``), identity when the tag defines it."""
    import hdtfusion as hf

    if values is None:
        return hf.Transform.identity()
    x, y, z, *q = values
    try:
        return hf.Transform.from_quaternion(q, [x, y, z])
    except hf.InputError as exc:
        raise hf.InputError(f"--tag-pose: {exc}") from None


def _describe(parent: str, child: str, transform) -> str:
    """One line: ``parent <- child`` with the translation and the quaternion."""
    q, t = transform.as_quat_tuple(), transform.translation
    return (
        f"{parent} <- {child}: translation [{t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}] m, rotation (xyzw) "
        f"[{q[0]:.5f}, {q[1]:.5f}, {q[2]:.5f}, {q[3]:.5f}]"
    )


def _entry_yaml(parent: str, child: str, transform) -> str:
    """One ``static_transforms`` entry as YAML text."""
    import yaml

    q, t = transform.as_quat_tuple(), transform.translation.tolist()
    entry = {"parent": parent, "child": child, "translation": [round(v, 6) for v in t],
             "rotation": [round(v, 8) for v in q]}  # fmt: skip
    return yaml.safe_dump({"static_transforms": [entry]}, default_flow_style=None, sort_keys=False)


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
    head = (
        f"# hdtfusion calibrate cameras: {cal.inliers} of {cal.frames} frame pairs over {cal.overlap_s:.0f} s;\n"
        f"# standard error {1000 * cal.translation_se_m:.1f} mm, {cal.rotation_se_deg:.3f} deg\n"
    )
    return head + _entry_yaml(parent, child, cal.transform)
