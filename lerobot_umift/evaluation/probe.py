"""What a trained acp_umift checkpoint has learnt, measured on its own training frames.

Two questions a rollout cannot answer: how close are the executed actions to the labels (the fit),
and which inputs move them (does the policy look at the images, the finger forces, its past poses)?
For ``samples`` random frames of the dataset (``first_frames``: only among the first frames of each
episode, where the approach is decided), with the same denoising noise throughout:

- ``executed_position_error_m``: mean distance of the executed reference positions to the labels.
- ``label_spread_m``: the same distance between the labelled motions (relative to the current
  position) of two different frames; a policy that ignored its observations would score about this.
- ``label_motion_m`` and ``executed_motion_m``: how far the labelled and the executed reference
  positions go from the current position. A policy that hedges between demonstrations it cannot
  tell apart moves much less than the labels.
- ``axis_fit``: per axis of the dataset's poses (x, y, z), the least-squares slope and the correlation of the
  executed chunk's end against the label chunk's end, both relative to the current position
  (:func:`axis_fit`). A slope near 0 on one axis means the policy leaves that part of the motion
  out, which the single distance above can hide.
- ``sensitivity_m``: for each input group, the mean change of the executed reference positions when
  that input is taken from another frame. The pose history is swapped as motion: the other frame's
  past poses, relative to its current pose, are re-anchored at this frame's current pose.
- ``grasp_force_follow`` (acp and dp_force): which input tells the policy whether it holds the
  object. Over the pairs of frames whose grasp-force labels differ by at least
  ``GRASP_PHASE_GAP_N`` (one frame before the grasp, one after), the mean fraction of the way the
  executed grasp force moves towards the other frame's label when one input group is taken from
  the other frame (:func:`follow_fraction`): about 1 when that input alone decides the grasp force,
  about 0 when the policy ignores it for the grasp.

``umift probe-policy CHECKPOINT --repo-id ... --root ...`` prints them.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_umift import features as F

IMAGES = "images"
POSE_HISTORY = "pose history"
WRENCH = "wrench window"
GRASP_PHASE_GAP_N = 5.0  # pairs whose grasp-force labels differ by this much straddle the grasp


def _shown(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"


@dataclass(frozen=True)
class ProbeReport:
    """Fit and input sensitivity of a checkpoint on ``samples`` dataset frames (distances in metres)."""

    samples: int
    executed_position_error_m: float
    label_spread_m: float
    label_motion_m: float
    executed_motion_m: float
    first_frames: int | None = None  # the frames were drawn among the first this many of each episode
    stiffness_error_n_per_m: float | None = None  # acp only
    spring_force_error_n: float | None = None  # acp only: k * (virtual - reference), what the press asks for
    label_spring_force_n: float | None = None  # acp only: the labels' mean spring force, for scale
    grasp_force_error_n: float | None = None  # acp and dp_force
    gripper_width_error_mm: float | None = None  # acp and dp_force
    sensitivity_m: dict[str, float] = field(default_factory=dict)
    axis_fit: tuple[tuple[float | None, float | None], ...] = ()  # (slope, correlation) for x, y, z; see axis_fit()
    grasp_phase_pairs: int = 0  # acp and dp_force: probed pairs whose grasp-force labels differ by >= GRASP_PHASE_GAP_N
    grasp_force_follow: dict[str, float] = field(default_factory=dict)  # input group -> follow_fraction() over those pairs

    def lines(self) -> list[str]:
        """Human-readable summary."""
        where = "" if self.first_frames is None else f" among the first {self.first_frames} of each episode"
        out = [
            (
                f"{self.samples} frames{where}; executed reference position vs label: {1e3 * self.executed_position_error_m:.1f} mm "
                f"(labelled motions of two different frames: {1e3 * self.label_spread_m:.1f} mm)"
            ),
            (
                f"distance from the current position: labels {1e3 * self.label_motion_m:.1f} mm, "
                f"executed {1e3 * self.executed_motion_m:.1f} mm"
            ),
        ]
        if self.axis_fit:
            fits = ", ".join(
                f"{axis} {_shown(slope)} (r {_shown(r)})" for axis, (slope, r) in zip("xyz", self.axis_fit, strict=True)
            )
            out.append(f"executed motion vs labelled, per axis, slope (correlation): {fits}")
        if self.stiffness_error_n_per_m is not None:
            out.append(f"executed stiffness vs label: {self.stiffness_error_n_per_m:.0f} N/m")
        if self.spring_force_error_n is not None:
            out.append(
                f"executed spring force k x (virtual - reference) vs label: {self.spring_force_error_n:.2f} N "
                f"(the labels' mean: {self.label_spring_force_n:.2f} N)"
            )
        if self.grasp_force_error_n is not None:
            out.append(f"executed grasp force vs label: {self.grasp_force_error_n:.2f} N")
        if self.gripper_width_error_mm is not None:
            out.append(f"executed gripper width vs label: {self.gripper_width_error_mm:.2f} mm")
        for name, change in self.sensitivity_m.items():
            out.append(f"taking the {name} from another frame moves the executed positions by {1e3 * change:.1f} mm")
        if self.grasp_force_error_n is not None:
            if not self.grasp_force_follow:
                out.append(f"no probed pair straddles the grasp (grasp-force labels {GRASP_PHASE_GAP_N:.0f} N apart): "
                           "probe more --samples, or frames from the whole episode")
            for name, fraction in self.grasp_force_follow.items():
                out.append(
                    f"taking the {name} from a frame across the grasp ({self.grasp_phase_pairs} pairs, labels >= "
                    f"{GRASP_PHASE_GAP_N:.0f} N apart) carries the executed grasp force {fraction:.2f} of the way to its label"
                )
        return out


def follow_fraction(own: np.ndarray, swapped: np.ndarray, own_label: np.ndarray, other_label: np.ndarray,
                    min_gap: float) -> tuple[int, float | None]:
    """(pairs, mean fraction) over the pairs whose labels differ by at least ``min_gap``: how far a quantity moved,
    ``swapped - own``, as a fraction of the labels' difference ``other_label - own_label`` (1: all the way to the
    other frame's label; 0: unmoved; negative: away from it). The fraction is None when no pair qualifies."""
    own, swapped, own_label, other_label = (np.asarray(a, dtype=float) for a in (own, swapped, own_label, other_label))
    if min_gap <= 0:
        raise ValueError(f"min_gap must be positive (it keeps the fraction's denominator away from 0), got {min_gap}")
    gap = other_label - own_label
    straddling = np.abs(gap) >= min_gap
    if not straddling.any():
        return 0, None
    return int(straddling.sum()), float(np.mean((swapped - own)[straddling] / gap[straddling]))


def axis_fit(labelled: np.ndarray, executed: np.ndarray) -> tuple[tuple[float | None, float | None], ...]:
    """Per column of two (N, D) motion arrays: (least-squares slope of executed on labelled, correlation).

    Undefined values are None (so reports compare equal): both, for a column whose labels do not
    vary; the correlation, for one whose executed values do not vary (its slope is then 0).
    """
    labelled = np.asarray(labelled, dtype=float)
    executed = np.asarray(executed, dtype=float)
    if labelled.shape != executed.shape or labelled.ndim != 2:
        raise ValueError(f"axis_fit needs two (N, D) arrays of one shape, got {labelled.shape} and {executed.shape}")
    out: list[tuple[float | None, float | None]] = []
    for a, b in zip(labelled.T, executed.T, strict=True):
        if np.ptp(a) == 0:
            out.append((None, None))
            continue
        if np.ptp(b) == 0:
            out.append((0.0, None))
            continue
        da, db = a - a.mean(), b - b.mean()
        out.append((float(da @ db / (da @ da)), float(da @ db / np.sqrt((da @ da) * (db @ db)))))
    return tuple(out)


def reanchored_history(state, permutation):
    """``state`` (B, T, D) with each row's past poses replaced by row ``permutation[i]``'s motion."""
    from lerobot_policy_acp_umift.pose_ops import (
        absolute_pose9,
        pose9_to_matrix,
        relative_pose9,
    )

    poses = state[..., :9].double()
    other = poses[permutation]
    motion = relative_pose9(pose9_to_matrix(other[:, -1]), other)  # the other frame's history, relative to its current
    swapped = state.clone()
    swapped[..., :9] = absolute_pose9(pose9_to_matrix(poses[:, -1]), motion).to(state.dtype)
    return swapped


def load_checkpoint_and_dataset(checkpoint: str | Path, repo_id: str, root: str | Path):
    """(policy, preprocessor, dataset metadata) of an acp_umift ``checkpoint`` and the dataset it was trained on,
    refused with the fix when the dataset lacks an input or holds actions of another size."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from lerobot_umift.evaluation.rollout import load_policy

    policy, preprocessor, _ = load_policy(checkpoint)
    config = policy.config
    if config.type != "acp_umift":
        raise ValueError(f"{checkpoint} is a {config.type!r} policy; the probes read acp_umift checkpoints")
    info_path = Path(root) / "meta" / "info.json"
    if not info_path.is_file():
        raise FileNotFoundError(f"no LeRobotDataset at {root} (missing {info_path}); pass the --root the policy was trained on")
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    missing = [key for key in [*config.input_features, "action"] if key not in meta.features]
    if missing:
        raise ValueError(
            f"{root} lacks {missing}, which {checkpoint} was trained on: probe it on the dataset it was trained "
            "on (`umift label` writes the ACP action and the wrench window)"
        )
    expected, found = tuple(config.output_features["action"].shape), tuple(meta.features["action"]["shape"])
    if expected != found:
        raise ValueError(
            f"{checkpoint} predicts a {expected[0]}-D action but {root} holds {found[0]}-D actions: probe it on the "
            "dataset it was trained on (`umift label` writes the 21-D ACP action)"
        )
    return policy, preprocessor, meta


def first_frame_indices(episodes, first_frames: int) -> np.ndarray:
    """Dataset indices of the first ``first_frames`` frames of every episode (fewer where an episode is shorter)."""
    return np.concatenate([
        np.arange(start, min(start + first_frames, end))
        for start, end in zip(episodes["dataset_from_index"], episodes["dataset_to_index"], strict=True)
    ])


def probe_policy(
    checkpoint: str | Path, repo_id: str, root: str | Path, samples: int = 32, seed: int = 0, first_frames: int | None = None
) -> ProbeReport:
    """Measure the fit and input sensitivity of ``checkpoint`` on frames of the dataset at ``root``
    (with ``first_frames``, only on frames among the first ``first_frames`` of each episode)."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot_policy_acp_umift.modeling_acp_umift import with_time_axis
    from lerobot_policy_acp_umift.pose_ops import spring_force_n

    if samples < 2:
        raise ValueError(f"samples must be >= 2 (the label spread compares two frames), got {samples}")
    if first_frames is not None and first_frames < 1:
        raise ValueError(f"first_frames must be >= 1 (or None for every frame), got {first_frames}")
    policy, preprocessor, meta = load_checkpoint_and_dataset(checkpoint, repo_id, root)
    config = policy.config
    model = policy.acting_model
    keys = [*config.input_features, "action"]
    delta = {key: [i / meta.fps for i in config.observation_delta_indices] for key in config.input_features}
    delta["action"] = [i / meta.fps for i in config.action_delta_indices]
    dataset = LeRobotDataset(repo_id, root=root, delta_timestamps=delta)
    candidates = np.arange(len(dataset)) if first_frames is None else first_frame_indices(meta.episodes, first_frames)
    rng = np.random.default_rng(seed)
    frames = [dataset[int(i)] for i in rng.choice(candidates, size=min(samples, len(candidates)), replace=False)]
    batch = {key: torch.stack([frame[key] for frame in frames]) for key in keys}
    batch = with_time_axis(preprocessor(batch))  # LeRobot drops the time axis of a single observation step
    n = batch["action"].shape[0]
    noise = torch.randn(n, config.horizon, len(config.model_action_names), generator=torch.Generator().manual_seed(seed))
    start = config.n_obs_steps - 1 + config.action_lead_steps
    label = batch["action"][:, start : start + config.n_action_steps].float()
    permutation = torch.roll(torch.arange(n), 1)

    def distance(a, b) -> float:
        return float((a[..., :3] - b[..., :3]).norm(dim=-1).mean())

    with torch.no_grad():
        predicted = model.generate_actions(batch, noise=noise)
        swaps = {IMAGES: {key: batch[key][permutation] for key in (F.RGB_KEY, F.DEPTH_KEY) if key in batch}}
        swaps[POSE_HISTORY] = {"observation.state": reanchored_history(batch["observation.state"], permutation)}
        if config.uses_wrench:
            swaps[WRENCH] = {F.WRENCH_WINDOW_KEY: batch[F.WRENCH_WINDOW_KEY][permutation]}
        swapped_actions = {name: model.generate_actions({**batch, **swapped}, noise=noise) for name, swapped in swaps.items()}
        sensitivity = {name: distance(actions, predicted) for name, actions in swapped_actions.items()}

    acp = config.variant == "acp"
    grasp_phase_pairs, grasp_force_follow = 0, {}
    if config.variant != "dp":  # dp's grasp force is 0 by construction
        own_label = label[..., 20].mean(dim=1).numpy()
        own = predicted[..., 20].mean(dim=1).numpy()
        for name, actions in swapped_actions.items():
            grasp_phase_pairs, fraction = follow_fraction(
                own, actions[..., 20].mean(dim=1).numpy(), own_label, own_label[permutation.numpy()], GRASP_PHASE_GAP_N
            )
            if fraction is not None:
                grasp_force_follow[name] = fraction
    # The spread compares motions, not places: each label chunk relative to its own current position.
    current = batch["observation.state"][:, -1:, :3].float()
    motion = label[..., :3] - current
    executed_motion = predicted[..., :3] - current

    return ProbeReport(
        samples=n,
        executed_position_error_m=distance(predicted, label),
        label_spread_m=distance(motion[permutation], motion),
        label_motion_m=float(motion.norm(dim=-1).mean()),
        executed_motion_m=float(executed_motion.norm(dim=-1).mean()),
        first_frames=first_frames,
        stiffness_error_n_per_m=float((predicted[..., 18] - label[..., 18]).abs().mean()) if acp else None,
        spring_force_error_n=float((spring_force_n(predicted) - spring_force_n(label)).norm(dim=-1).mean()) if acp else None,
        label_spring_force_n=float(spring_force_n(label).norm(dim=-1).mean()) if acp else None,
        # only dp may train on the 10-D position action; the shape check above holds the rest to 21-D
        grasp_force_error_n=float((predicted[..., 20] - label[..., 20]).abs().mean()) if config.variant != "dp" else None,
        gripper_width_error_mm=float(1e3 * (predicted[..., 19] - label[..., 19]).abs().mean()) if config.variant != "dp" else None,
        sensitivity_m=sensitivity,
        axis_fit=axis_fit(motion[:, -1].numpy(), executed_motion[:, -1].numpy()),
        grasp_phase_pairs=grasp_phase_pairs,
        grasp_force_follow=grasp_force_follow,
    )


def run(args: argparse.Namespace) -> int:
    """Entry point of ``umift probe-policy``."""
    report = probe_policy(args.checkpoint, args.repo_id, args.root, args.samples, args.seed, args.first_frames)
    print("\n".join(report.lines()))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift probe-policy``."""
    parser = subparsers.add_parser("probe-policy", help="fit and input sensitivity of an acp_umift checkpoint on its dataset")
    parser.add_argument("checkpoint", help="a pretrained_model folder written by lerobot-train")
    parser.add_argument("--repo-id", required=True, help="the dataset's repo id (as given to lerobot-train)")
    parser.add_argument("--root", required=True, help="the dataset's local folder (as given to lerobot-train)")
    parser.add_argument("--samples", type=int, default=32, help="random frames to probe")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--first-frames", type=int, default=None,
                        help="draw the frames among the first N of each episode only (the approach to the object)")
    parser.set_defaults(func=run)
