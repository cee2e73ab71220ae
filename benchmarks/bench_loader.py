"""Training-loader cost: ``LeRobotDataset.__getitem__`` on a labelled UMI-FT dataset with the
``acp_umift`` delta timestamps, as ``lerobot-train`` builds them, with and without the full-rate
``observation.wrench_block`` (``umift label`` / ``umift label --keep-wrench-block``).

LeRobot fetches every ``observation.*`` feature at each observation step, and its custom row
formatting converts every column on each fetch, so a feature no policy reads still costs time in
every sample. Prints ms a sample for both layouts and their ratio, then the default layout under
each video decoder: PyAV, and torchcodec where it loads (it needs FFmpeg's shared libraries; LeRobot
decodes depth with PyAV either way).

    .venv/bin/python benchmarks/bench_loader.py [--episodes 20] [--frames 100] [--samples 200]
"""

from __future__ import annotations

import argparse
import random
import time

from offline_workdir import offline_workdir  # benchmarks/ is the script's folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes in the synthetic dataset")
    parser.add_argument("--frames", type=int, default=100, help="frames per episode (10 fps)")
    parser.add_argument("--image-size", type=int, default=96, help="RGB-D side, px")
    parser.add_argument("--samples", type=int, default=200, help="random samples timed per layout")
    args = parser.parse_args()

    workdir = offline_workdir("loader")

    from lerobot_umift.labels.dataset import label_dataset
    from lerobot_umift.labels.synthetic import write_dataset

    write_dataset(workdir / "raw", repo_id="local/raw", n_episodes=args.episodes, n_frames=args.frames, image_size=args.image_size)
    timings = {}
    for name, keep in (("without the block (default)", False), ("with the block (--keep-wrench-block)", True)):
        root = workdir / ("kept" if keep else "default")
        label_dataset("local/raw", workdir / "raw", f"local/{root.name}", root, keep_wrench_block=keep)
        timings[name] = time_samples(root, "pyav", args.samples)
        print(f"{name}, PyAV: {timings[name]:.1f} ms a sample")
    default, kept = timings.values()
    print(f"ratio with / without: {kept / default:.2f}x")

    from lerobot.utils.import_utils import get_safe_default_video_backend

    if get_safe_default_video_backend() != "torchcodec":
        print("torchcodec does not load here (no FFmpeg shared libraries): LeRobot decodes with PyAV")
        return
    torchcodec = time_samples(workdir / "default", "torchcodec", args.samples)
    print(f"without the block, torchcodec: {torchcodec:.1f} ms a sample; PyAV / torchcodec: {default / torchcodec:.2f}x")


def time_samples(root, video_backend: str, samples: int) -> float:
    """Mean ms of ``LeRobotDataset.__getitem__`` over ``samples`` random frames, with acp_umift's delta timestamps."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot_policy_acp_umift import AcpUmiftConfig

    repo_id = f"local/{root.name}"
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    dataset = LeRobotDataset(
        repo_id, root=root, delta_timestamps=resolve_delta_timestamps(AcpUmiftConfig(), meta), video_backend=video_backend
    )
    indices = random.Random(0).choices(range(len(dataset)), k=samples)
    dataset[indices[0]]  # open the video decoders
    start = time.perf_counter()
    for index in indices:
        dataset[index]
    return (time.perf_counter() - start) / len(indices) * 1000.0


if __name__ == "__main__":
    main()
