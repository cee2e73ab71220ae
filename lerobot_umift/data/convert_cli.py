"""``umift convert``: raw sessions or the public zarr replay buffer -> a LeRobotDataset v3."""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    """Add the ``convert`` parser."""
    parser = subparsers.add_parser(
        "convert",
        help="convert raw UMI-FT sessions or a public zarr replay buffer into a LeRobotDataset",
        description=(
            "Convert UMI-FT recordings into a LeRobotDataset v3 with the same features as lerobot-record "
            "--robot.type=umi_ft_handheld. SOURCE: a raw session folder (session.json, coinft_left.csv, "
            "coinft_right.csv, phone/poses.json, phone/rgb.mp4 + rgb_times.json, phone/depth.npz, optional "
            "gripper_width.csv; without it the width comes from the ArUco finger tags), a session whose phone/ is the "
            "app's export (poseTimes/poseTransforms JSON, RGB video or frames, depth frames; no session.json), a "
            "folder of such sessions, or the public pipeline's *.zarr replay buffer (zarr format 2)."
        ),
    )
    parser.add_argument("source", nargs="+", help="session folder(s), a folder of sessions, or a *.zarr replay buffer")
    parser.add_argument("--repo-id", required=True, help="dataset name, <user>/<name>")
    parser.add_argument("--root", required=True, help="dataset folder to create (must not exist)")
    parser.add_argument("--fps", type=int, default=10, help="dataset frame rate (default 10, as the recorder)")
    parser.add_argument("--image-height", type=int, default=240, help="frame height (default 240)")
    parser.add_argument("--image-width", type=int, default=320, help="frame width (default 320)")
    parser.add_argument("--task", default="handheld UMI-FT demonstration", help="language instruction stored with every frame")
    parser.add_argument("--keep-partial", action="store_true", help="keep an episode cut short by a stream dropout")
    parser.add_argument("--fill-missing-depth", action="store_true", help="zarr episodes without depth get an all-zero depth map")
    parser.add_argument(
        "--zarr-poses",
        choices=("tcp", "camera"),
        default="tcp",
        help="what a zarr's ts_pose_fb_0 is: the TCP pose (default: the public training code reads it as the end "
        "effector's) or the phone camera's (then the iPhone mount's camera-to-TCP transform is applied, SPEC 3)",
    )
    parser.add_argument("--open-width-m", type=float, default=0.11, help="fully open width for ArUco calibration (m)")
    parser.add_argument("--closed-width-m", type=float, default=0.0, help="fully closed width for ArUco calibration (m)")
    parser.add_argument("--width-calibration", default=None, help="ArUco width calibration JSON to use for sessions without gripper_width.csv")
    parser.add_argument("--width-clip", default=None, help="video of the gripper opening and closing fully, to calibrate ArUco widths from")
    parser.add_argument("--estimate-clock-offset", action="store_true", help="estimate and report each session's residual phone clock offset from a tap")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Convert and print the summary; one clear line on bad input."""
    import numpy as np

    from lerobot_umift.data.converter import ConversionError, ConvertConfig, convert
    from lerobot_umift.recording.assembler import public_camera_T_tcp

    try:
        config = ConvertConfig(
            repo_id=args.repo_id,
            root=args.root,
            fps=args.fps,
            image_height=args.image_height,
            image_width=args.image_width,
            task=args.task,
            keep_partial=args.keep_partial,
            fill_missing_depth=args.fill_missing_depth,
            zarr_camera_T_tcp=tuple(map(tuple, public_camera_T_tcp() if args.zarr_poses == "camera" else np.eye(4))),
            open_width_m=args.open_width_m,
            closed_width_m=args.closed_width_m,
            width_calibration=args.width_calibration,
            width_clip=args.width_clip,
            estimate_clock_offset=args.estimate_clock_offset,
        )
        summary = convert(args.source, config, progress=not args.no_progress)
    except (ConversionError, ValueError) as error:
        print(f"umift convert: {error}", file=sys.stderr)
        return 2
    print(f"wrote {args.root} ({args.repo_id})")
    for line in summary.lines():
        print(line)
    return 0 if summary.saved else 1
