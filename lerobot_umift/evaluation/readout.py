"""Do a checkpoint's image encoders know where the demonstration goes next? Linear readouts on the approach.

``umift probe-policy`` measures whether the actions move with the images. This asks the question
before it: do the encoders' features hold the information at all? On the first frames of each
episode (where a demonstration moves to the object, which only the images show), it regresses the
demonstrated TCP motion over the next ``ahead_steps`` frames, in the current TCP frame, on

- the checkpoint's RGB and depth encoder features (its spatial soft-argmax keypoints or pooled feature),
  as the policy acts (centre crop) and as its head saw them in training (random crops, where the
  checkpoint's ``crop_ratio`` is below 1: a crop shifts the image by up to ``(1 - crop_ratio)`` of its
  size, and moves every image position with it),
- the same encoders freshly initialised (what training added to them),
- the RGB image itself at 24x24 grey (what a linear readout of the pixels can find),

by ridge regression cross-validated across episodes: an episode's frames are never on both sides,
so a readout cannot pass by recognising the episode. Held-out R^2 per axis: near 1, the features
say where the motion goes; near 0 or below, they do not.

The readout standardises every feature, so it finds information at any scale; the head does not.
Beside each R^2 the report gives the features' spread as the head receives them (the median over
features of the standard deviation across frames): soft-argmax keypoints that hardly move from one
scene to the next (0.001 of the image's half-width) feed the head a near-constant conditioning even
where the readout finds the scene in them (``--policy.image_feature_norm=batch`` rescales them).

``umift probe-encoder CHECKPOINT --repo-id ... --root ...`` prints it.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_umift import features as F
from lerobot_umift.evaluation.probe import first_frame_indices, load_checkpoint_and_dataset
from lerobot_umift.geometry import relative_pose

DEFAULT_PENALTIES = (0.1, 1.0, 10.0, 100.0, 1000.0)
PIXEL_READOUT_SIZE = 24
TRAINED_RGB = "trained rgb encoder"
TRAINED_DEPTH = "trained depth encoder"
TRAINED_RGB_RANDOM_CROP = "trained rgb, training crops"
TRAINED_DEPTH_RANDOM_CROP = "trained depth, training crops"
FRESH_RGB = "untrained rgb encoder"
FRESH_DEPTH = "untrained depth encoder"
PIXELS = f"rgb pixels {PIXEL_READOUT_SIZE}x{PIXEL_READOUT_SIZE} grey"


def tcp_frame_motion(world_T_now: np.ndarray, world_T_later: np.ndarray) -> np.ndarray:
    """(N, 3): where the TCP goes from ``world_T_now`` to ``world_T_later`` (both N x 4 x 4), in the TCP frame of now."""
    return relative_pose(world_T_now, world_T_later)[:, :3, 3]


def median_feature_spread(features: np.ndarray) -> float:
    """Median over the columns of ``features`` (N x D) of each column's standard deviation across the N rows."""
    features = np.asarray(features, dtype=float)
    if features.ndim != 2 or len(features) < 2:
        raise ValueError(f"features must be N x D with N >= 2, got shape {features.shape}")
    return float(np.median(features.std(0)))


def grouped_ridge_r2(
    features: np.ndarray, targets: np.ndarray, groups: np.ndarray, penalties=DEFAULT_PENALTIES, folds: int = 5
) -> tuple[np.ndarray, float]:
    """(held-out R^2 per target column, the penalty that gave it) of a ridge readout of ``targets`` (N x T)
    from ``features`` (N x D), cross-validated over ``folds`` folds of whole groups (``groups``: N labels).

    Features are standardised with each training fold's statistics; the intercept is not penalised.
    The penalty is the one of ``penalties`` with the best mean R^2, so the figure is slightly optimistic
    (one of five choices on the same folds), equally so for every feature set compared.
    """
    features, targets = np.asarray(features, dtype=float), np.asarray(targets, dtype=float)
    groups = np.asarray(groups)
    if features.ndim != 2 or targets.ndim != 2 or not len(features) == len(targets) == len(groups):
        raise ValueError(f"features (N x D), targets (N x T) and groups (N) must agree, got {features.shape}, {targets.shape}, {groups.shape}")
    unique = np.unique(groups)
    if len(unique) < 2:
        raise ValueError(f"a cross-validated readout needs frames of at least 2 episodes, got {len(unique)}")
    fold_of_group = {group: i % min(folds, len(unique)) for i, group in enumerate(unique)}
    fold = np.array([fold_of_group[group] for group in groups])
    total = ((targets - targets.mean(0)) ** 2).sum(0)
    best: tuple[np.ndarray, float] | None = None
    for penalty in penalties:
        predicted = np.zeros_like(targets)
        for k in np.unique(fold):
            train, test = fold != k, fold == k
            mean, std = features[train].mean(0), features[train].std(0) + 1e-8
            design = np.c_[(features[train] - mean) / std, np.ones(train.sum())]
            regulariser = penalty * np.eye(design.shape[1])
            regulariser[-1, -1] = 0.0
            weights = np.linalg.solve(design.T @ design + regulariser, design.T @ targets[train])
            predicted[test] = np.c_[(features[test] - mean) / std, np.ones(test.sum())] @ weights
        r2 = 1.0 - ((predicted - targets) ** 2).sum(0) / np.where(total > 0, total, np.inf)
        if best is None or r2.mean() > best[0].mean():
            best = (r2, float(penalty))
    return best


@dataclass(frozen=True)
class ReadoutReport:
    """Held-out R^2 (x, y, z) of each feature set's readout of the demonstrated motion."""

    frames: int
    episodes: int
    first_frames: int
    ahead_steps: int
    motion_std_m: tuple[float, float, float]
    r2: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    dims: dict[str, int] = field(default_factory=dict)
    spread: dict[str, float] = field(default_factory=dict)

    def lines(self) -> list[str]:
        """The report as printed by ``umift probe-encoder``."""
        spread = ", ".join(f"{axis} {1000 * std:.1f}" for axis, std in zip("xyz", self.motion_std_m, strict=True))
        out = [
            f"{self.frames} frames (the first {self.first_frames} of {self.episodes} episodes); the TCP motion over the "
            f"next {self.ahead_steps} frames, in the TCP frame, spreads (std, mm) {spread}",
            "held-out R^2 of a ridge readout (episodes never on both sides), x / y / z; the features' median spread:",
        ]
        for name, r2 in self.r2.items():
            out.append(
                f"  {name:30s} ({self.dims[name]:4d} features): " + " / ".join(f"{value:5.2f}" for value in r2)
                + f"   spread {self.spread[name]:.2g}"
            )
        return out


def encoder_readout(
    checkpoint: str | Path, repo_id: str, root: str | Path, first_frames: int = 5, ahead_steps: int = 15, seed: int = 0
) -> ReadoutReport:
    """Read the demonstrated motion out of ``checkpoint``'s encoders on the first frames of its dataset
    (the motion ``ahead_steps`` frames on, or to the episode's last frame where it ends sooner)."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot_policy_acp_umift.modeling_acp_umift import ImageEncoder, with_time_axis
    from lerobot_policy_acp_umift.pose_ops import pose9_to_matrix

    if first_frames < 1 or ahead_steps < 1:
        raise ValueError(f"first_frames and ahead_steps must be >= 1, got {first_frames} and {ahead_steps}")
    policy, preprocessor, meta = load_checkpoint_and_dataset(checkpoint, repo_id, root)
    model = policy.acting_model
    dataset = LeRobotDataset(repo_id, root=root)
    episodes = meta.episodes
    now = first_frame_indices(episodes, first_frames)
    episode_of = np.searchsorted(np.asarray(episodes["dataset_to_index"]), now, side="right")
    later = np.minimum(now + ahead_steps, np.asarray(episodes["dataset_to_index"])[episode_of] - 1)
    frames = [dataset[int(i)] for i in now]
    # only the pose of the later frames: read from the table, without decoding their video frames
    later_state = torch.stack(list(dataset.hf_dataset.select(later.tolist())["observation.state"]))
    batch = {key: torch.stack([frame[key] for frame in frames]) for key in policy.config.input_features}
    batch = with_time_axis(preprocessor(batch))
    state_now = torch.stack([frame["observation.state"] for frame in frames])
    motion = tcp_frame_motion(pose9_to_matrix(state_now[:, :9]).numpy(), pose9_to_matrix(later_state[:, :9]).numpy())

    rgb = batch[F.RGB_KEY][:, -1].float()
    depth = model.depth_to_image(batch[F.DEPTH_KEY][:, -1].float())
    torch.manual_seed(seed)
    fresh_rgb, fresh_depth = ImageEncoder(policy.config).eval(), ImageEncoder(policy.config).eval()
    with torch.no_grad():
        feature_sets = {
            TRAINED_RGB: model.rgb_encoder(rgb),
            TRAINED_DEPTH: model.depth_encoder(depth),
            TRAINED_RGB_RANDOM_CROP: model.rgb_encoder.encode_cropped(model.rgb_encoder.crop_resize(rgb, random=True)),
            TRAINED_DEPTH_RANDOM_CROP: model.depth_encoder.encode_cropped(model.depth_encoder.crop_resize(depth, random=True)),
            FRESH_RGB: fresh_rgb(rgb),
            FRESH_DEPTH: fresh_depth(depth),
            PIXELS: torch.nn.functional.interpolate(rgb.mean(1, keepdim=True), size=(PIXEL_READOUT_SIZE,) * 2, mode="area").flatten(1),
        }
    r2, dims, spread = {}, {}, {}
    for name, values in feature_sets.items():
        values = values.float().numpy()
        r2[name] = tuple(float(v) for v in grouped_ridge_r2(values, motion, episode_of)[0])
        dims[name] = values.shape[1]
        spread[name] = median_feature_spread(values)
    return ReadoutReport(
        frames=len(now), episodes=len(np.unique(episode_of)), first_frames=first_frames, ahead_steps=ahead_steps,
        motion_std_m=tuple(float(v) for v in motion.std(0)), r2=r2, dims=dims, spread=spread,
    )


def run(args: argparse.Namespace) -> int:
    """Entry point of ``umift probe-encoder``."""
    report = encoder_readout(args.checkpoint, args.repo_id, args.root, args.first_frames, args.ahead_steps, args.seed)
    print("\n".join(report.lines()))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift probe-encoder``."""
    parser = subparsers.add_parser(
        "probe-encoder", help="can a linear readout of an acp_umift checkpoint's encoders tell where its demonstrations go?"
    )
    parser.add_argument("checkpoint", help="a pretrained_model folder written by lerobot-train")
    parser.add_argument("--repo-id", required=True, help="the dataset's repo id (as given to lerobot-train)")
    parser.add_argument("--root", required=True, help="the dataset's local folder (as given to lerobot-train)")
    parser.add_argument("--first-frames", type=int, default=5, help="frames read at the start of each episode")
    parser.add_argument("--ahead-steps", type=int, default=15, help="the motion is measured this many frames ahead")
    parser.add_argument("--seed", type=int, default=0, help="initialises the untrained encoders")
    parser.set_defaults(func=run)
