"""``umift label``: write the ACP-labelled copy of a recorded dataset (SPEC 5)."""

from __future__ import annotations

import argparse
import sys

from lerobot_umift.data.wrench_frames import AUTO, WRENCH_FRAMES, WrenchFramesError
from lerobot_umift.labels.acp import AcpLabelConfig
from lerobot_umift.labels.dataset import MissingFeaturesError, label_dataset


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``label`` subcommand."""
    defaults = AcpLabelConfig()
    parser = subparsers.add_parser(
        "label",
        help="compute ACP labels (virtual target, stiffness, grasp force) and write a labelled LeRobotDataset",
        description="Reads SRC_REPO_ID with LeRobot's loader and writes a copy whose action is the 21-D ACP action "
        "(features.ACP_ACTION_NAMES) plus action.position (pose9 + width) for the DP baseline.",
    )
    parser.add_argument("repo_id", metavar="SRC_REPO_ID", help="source dataset repo id (e.g. local/wipe_raw)")
    parser.add_argument("--root", default=None, help="source dataset folder (default: $HF_LEROBOT_HOME/SRC_REPO_ID)")
    parser.add_argument("--output-repo-id", required=True, help="repo id of the labelled dataset")
    parser.add_argument("--output-root", required=True, help="folder of the labelled dataset (must not exist)")
    parser.add_argument("--k-max", type=float, default=defaults.k_max_n_per_m, help="stiffness in free motion, N/m")
    parser.add_argument("--k-min", type=float, default=defaults.k_min_n_per_m, help="stiffness in firm contact, N/m")
    parser.add_argument("--f-low", type=float, default=defaults.f_low_n, help="force below which k = k_max, N")
    parser.add_argument("--f-high", type=float, default=defaults.f_high_n, help="force above which k = k_min, N")
    parser.add_argument(
        "--window", type=int, default=defaults.smoothing_window_samples, help="moving-average window, samples at 360 Hz"
    )
    parser.add_argument(
        "--wrench-frames",
        choices=(AUTO, *WRENCH_FRAMES),
        default=AUTO,
        help="sensor frames of the source's finger wrenches: 'auto' (default) reads meta/umift_wrench_frames.json, "
        "which umift convert writes ('public' for the public pipeline's zarr buffers), and takes 'umift' (this "
        "project's mounts, as lerobot-record and umift sim-record give them) where there is none",
    )
    parser.add_argument(
        "--keep-wrench-block",
        action="store_true",
        help="also copy the full-rate observation.wrench_block (no policy reads it, and it makes lerobot-train's "
        "loader about twice as slow; the source dataset keeps it either way)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Label the dataset named on the command line and print a summary."""
    flags = {"k_max_n_per_m": "--k-max", "k_min_n_per_m": "--k-min", "f_low_n": "--f-low", "f_high_n": "--f-high",
             "smoothing_window_samples": "--window"}
    try:
        config = AcpLabelConfig(**{field: getattr(args, flag[2:].replace("-", "_")) for field, flag in flags.items()})
    except ValueError as error:
        message = str(error)
        for field, flag in flags.items():
            message = message.replace(f"AcpLabelConfig.{field}", flag).replace(field, flag)
        print(f"umift label: {message}", file=sys.stderr)
        return 2
    try:
        dataset = label_dataset(
            args.repo_id,
            args.root,
            args.output_repo_id,
            args.output_root,
            config,
            keep_wrench_block=args.keep_wrench_block,
            wrench_frames=args.wrench_frames,
        )
    except (MissingFeaturesError, WrenchFramesError, FileExistsError, FileNotFoundError) as error:
        print(f"umift label: {error}", file=sys.stderr)
        return 2
    stiffness = dataset.meta.stats["action"]
    print(
        f"wrote {dataset.meta.total_episodes} episodes, {dataset.meta.total_frames} frames to {dataset.root}; "
        f"stiffness range {float(stiffness['min'][18]):.0f}..{float(stiffness['max'][18]):.0f} N/m"
    )
    return 0
