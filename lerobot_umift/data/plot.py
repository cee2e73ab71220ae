"""``umift plot-episode``: one PNG of an episode's finger wrenches, grasp force, gripper width and RGB thumbnails.

Wrenches are drawn at full rate from the lossless per-frame block (every CoinFT sample), not the
one-per-frame state values; it reads a raw recording (block flattened in ``observation.state``) or a
dataset with the 2-D ``observation.wrench_block`` (``umift label --keep-wrench-block``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from lerobot_umift.features import RGB_KEY, STATE_SLICES, WRENCH_BLOCK_KEY, WRENCH_WINDOW_KEY, block_rows_from_names, split_raw_state
from lerobot_umift.recording.alignment import unblock

FIGURE_SIZE_IN = (12.0, 10.0)
FIGURE_DPI = 100  # -> a 1200 x 1000 px PNG
THUMBNAILS = 4


class PlotError(ValueError):
    """The dataset or episode cannot be plotted; the message names the fix."""


def episode_series(dataset, episode: int) -> dict[str, np.ndarray]:
    """Full-rate wrench times and values, and per-frame times and widths, of one episode."""
    if not 0 <= episode < dataset.num_episodes:
        raise PlotError(
            f"episode {episode} does not exist: the dataset has {dataset.num_episodes} episode(s), "
            f"numbered 0..{dataset.num_episodes - 1}"
        )
    meta = dataset.meta.episodes[episode]
    start, stop = int(meta["dataset_from_index"]), int(meta["dataset_to_index"])
    rows = dataset.hf_dataset.select(range(start, stop))
    frame_times = np.asarray(rows["timestamp"], dtype=float)
    states = np.stack([np.asarray(s, dtype=np.float32) for s in rows["observation.state"]])
    features = dataset.features
    if WRENCH_BLOCK_KEY in features:
        blocks = np.stack([np.asarray(b, dtype=np.float32) for b in rows[WRENCH_BLOCK_KEY]])
        state = states[:, :22]
    else:
        names = features["observation.state"]["names"]
        block_rows = block_rows_from_names(names)
        if block_rows == 0:
            if WRENCH_WINDOW_KEY in features:  # a `umift label` output, written without the block
                raise PlotError(
                    "this labelled dataset has no full-rate wrench block (`umift label` leaves it out): plot the "
                    "dataset it was labelled from, or label again with --keep-wrench-block"
                )
            raise PlotError("this dataset has no full-rate wrench block: record it with umi_ft_handheld or convert it with `umift convert`")
        state, blocks = split_raw_state(states, block_rows)
    wrench_times, wrenches = unblock(blocks, frame_times)
    return {
        "indices": np.arange(start, stop),
        "frame_times_s": frame_times,
        "width_m": state[:, STATE_SLICES["gripper_width_m"]].reshape(-1),
        "wrench_times_s": wrench_times,
        "wrench_left": wrenches[:, :6],
        "wrench_right": wrenches[:, 6:12],
    }


def plot_episode(dataset, episode: int, output: str | Path) -> Path:
    """Write the episode plot to ``output`` (PNG, 1200 x 1000 px)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lerobot_umift.data.wrench_frames import finger_geometry, resolve_wrench_frames

    series = episode_series(dataset, episode)
    t = series["wrench_times_s"]
    left, right = series["wrench_left"], series["wrench_right"]
    frames, _ = resolve_wrench_frames("auto", dataset.root)
    grasp_n = finger_geometry(frames).grasp_force_n(left, right)

    figure = plt.figure(figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI)
    grid = figure.add_gridspec(5, THUMBNAILS, height_ratios=[1.1, 1, 1, 1, 1])
    picks = np.linspace(0, len(series["indices"]) - 1, THUMBNAILS).round().astype(int)
    for column, pick in enumerate(picks):
        axis = figure.add_subplot(grid[0, column])
        if RGB_KEY in dataset.features:
            image = dataset[int(series["indices"][pick])][RGB_KEY].numpy().transpose(1, 2, 0)
            axis.imshow(np.clip(image, 0, 1) if image.dtype != np.uint8 else image)
        axis.set_title(f"t = {series['frame_times_s'][pick]:.1f} s", fontsize=9)
        axis.axis("off")
    axes = [figure.add_subplot(grid[row, :]) for row in range(1, 5)]
    for axis, (finger, wrench) in zip(axes[:2], (("left", left), ("right", right))):
        for k, label in enumerate(("fx", "fy", "fz")):
            axis.plot(t, wrench[:, k], lw=0.8, label=label)
        axis.set_ylabel(f"{finger} force (N)")
        axis.legend(loc="upper right", fontsize=8, ncol=3)
    for finger, wrench, style in (("left", left, "-"), ("right", right, "--")):
        for k, label in enumerate(("tx", "ty", "tz")):
            axes[2].plot(t, wrench[:, 3 + k], style, lw=0.8, label=f"{finger} {label}")
    axes[2].set_ylabel("torque (N·m)")
    axes[2].legend(loc="upper right", fontsize=7, ncol=6)
    axes[3].plot(t, grasp_n, color="tab:red", lw=0.9, label=f"grasp force ({frames} sensor frames)")
    axes[3].set_ylabel("grasp force (N)", color="tab:red")
    width_axis = axes[3].twinx()
    width_axis.step(series["frame_times_s"], 1000 * series["width_m"], where="post", color="tab:blue", label="width")
    width_axis.set_ylabel("gripper width (mm)", color="tab:blue")
    axes[3].set_xlabel("time in episode (s)")
    for axis in axes:
        axis.grid(alpha=0.3)
        axis.set_xlim(series["frame_times_s"][0] - 0.1, series["frame_times_s"][-1])
    figure.suptitle(f"{dataset.repo_id} episode {episode}: {len(t)} force samples per finger, {len(series['indices'])} frames")
    figure.subplots_adjust(left=0.07, right=0.93, top=0.93, bottom=0.06, hspace=0.35)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=FIGURE_DPI)
    plt.close(figure)
    return output


def register(subparsers) -> None:
    """Add the ``plot-episode`` parser."""
    parser = subparsers.add_parser(
        "plot-episode",
        help="plot an episode's finger wrenches, grasp force, gripper width and RGB thumbnails to a PNG",
        description="Plot one episode of a UMI-FT LeRobotDataset (raw or labelled): full-rate wrenches of both fingers, grasp force, width, thumbnails.",
    )
    parser.add_argument("dataset_root", help="dataset folder (the --root it was written to)")
    parser.add_argument("episode", type=int, help="episode index (0-based)")
    parser.add_argument("--repo-id", default=None, help="dataset name (default local/<folder name>)")
    parser.add_argument("--output", required=True, help="PNG to write")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load, plot, report the path; one clear line on bad input."""
    root = Path(args.dataset_root)
    if not (root / "meta" / "info.json").exists():
        print(f"umift plot-episode: {root} is not a LeRobotDataset (no meta/info.json): pass the folder given as --root when it was written", file=sys.stderr)
        return 2
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(args.repo_id or f"local/{root.name}", root=root)
    from lerobot_umift.data.wrench_frames import WrenchFramesError

    try:
        path = plot_episode(dataset, args.episode, args.output)
    except (PlotError, WrenchFramesError) as error:
        print(f"umift plot-episode: {error}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0
