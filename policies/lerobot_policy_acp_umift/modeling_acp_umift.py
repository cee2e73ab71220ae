"""The Adaptive Compliance Policy (SPEC 6): RGB-D + finger-force encoders, one fusion layer, a diffusion head.

Reuses LeRobot's ``DiffusionConditionalUnet1d`` (FiLM-conditioned 1-D UNet) and the diffusers DDIM
scheduler. Differences from the public ACP code, on purpose: every module is trained (the public
code never gave the force encoder, fusion layer and projection to the optimiser), and the action
chunk is normalised after it is made relative to the current pose, with the statistics of those
relative quantities.
"""

from __future__ import annotations

import contextvars
import copy
import logging
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.modeling_diffusion import DiffusionConditionalUnet1d
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.policies.utils import populate_queues
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_umift import features as UF

from .configuration_acp_umift import DEPTH_UNITS, SPRING_FORCE_NAMES, AcpUmiftConfig
from .ema import update_average
from .pose_ops import dataset_action_to_model, model_action_to_absolute, pose9_to_matrix, relative_pose9

logger = logging.getLogger(__name__)

# Set while AcpUmiftPolicy.from_pretrained builds the model it then fills with a checkpoint's weights.
_LOADING_CHECKPOINT: contextvars.ContextVar[bool] = contextvars.ContextVar("acp_umift_loading_checkpoint", default=False)

OBS_KEYS = (OBS_STATE, UF.RGB_KEY, UF.DEPTH_KEY, UF.WRENCH_WINDOW_KEY)
# Range of the farthest depth pixel of any view, in metres: beyond it the depth unit is wrong.
PLAUSIBLE_FARTHEST_DEPTH_M = (0.02, 100.0)
FEATURE_NORM_EPS = 1e-8  # variance floor of the image-feature BatchNorm (std 1e-4 in image units)
# Smallest normalisation range per kind of dimension, so a constant label (e.g. stiffness always
# k_max in a free-space dataset) does not blow up.
_MIN_RANGE = {"position": 1e-3, "stiffness": 1.0, "width": 1e-3, "force": 0.1, "spring_force": 0.1}


def _dimension_kinds(names: tuple[str, ...]) -> list[str]:
    kinds = []
    for name in names:
        field = name.split(".")[-1]
        if name in SPRING_FORCE_NAMES:
            kinds.append("spring_force")
        elif field in ("x", "y", "z"):
            kinds.append("position")
        elif field.startswith("r") and field[1:].isdigit():
            kinds.append("rotation")
        elif name == UF.STIFFNESS_NAME:
            kinds.append("stiffness")
        elif name == UF.ACTION_WIDTH_NAME:
            kinds.append("width")
        else:
            kinds.append("force")
    return kinds


class MinMaxNormalizer(nn.Module):
    """Min-max to [-1, 1] per dimension, identity on rotation rows (already in [-1, 1]).

    ``kinds`` names each dimension (``position``, ``rotation``, ``stiffness``, ``width``, ``force``);
    ``fallback`` gives each kind's bounds until :meth:`set_bounds` sets the dataset's.
    """

    def __init__(self, kinds: list[str], fallback: dict[str, tuple[float, float]]):
        super().__init__()
        self.register_buffer("minmax_mask", torch.tensor([k != "rotation" for k in kinds]))
        self.register_buffer("min_range", torch.tensor([_MIN_RANGE.get(k, 1.0) for k in kinds]))
        self.register_buffer("low", torch.tensor([fallback[k][0] for k in kinds], dtype=torch.float32))
        self.register_buffer("high", torch.tensor([fallback[k][1] for k in kinds], dtype=torch.float32))

    def set_bounds(self, low: np.ndarray, high: np.ndarray) -> None:
        """Set the min-max bounds; ranges below the per-kind minimum are widened."""
        low_t = torch.as_tensor(np.asarray(low), dtype=torch.float32, device=self.low.device)
        high_t = torch.as_tensor(np.asarray(high), dtype=torch.float32, device=self.low.device)
        if low_t.shape != self.low.shape or high_t.shape != self.high.shape:
            raise ValueError(f"bounds must have shape {tuple(self.low.shape)}, got {tuple(low_t.shape)}")
        centre = 0.5 * (low_t + high_t)
        half = torch.maximum(0.5 * (high_t - low_t), 0.5 * self.min_range.to(low_t))
        self.low.copy_(centre - half)
        self.high.copy_(centre + half)

    def normalize(self, x: Tensor) -> Tensor:
        scaled = 2.0 * (x - self.low) / (self.high - self.low) - 1.0
        return torch.where(self.minmax_mask, scaled, x)

    def unnormalize(self, x: Tensor) -> Tensor:
        scaled = (x + 1.0) * 0.5 * (self.high - self.low) + self.low
        return torch.where(self.minmax_mask, scaled, x)


def _fallback_bounds(config: AcpUmiftConfig) -> dict[str, tuple[float, float]]:
    return {
        "position": (-config.fallback_position_range_m, config.fallback_position_range_m),
        "rotation": (-1.0, 1.0),
        "stiffness": (config.k_min_n_per_m, config.k_max_n_per_m),
        "width": (0.0, 0.11),  # WSG50 stroke (issue 3)
        "force": (0.0, 30.0),
        "spring_force": (-25.0, 25.0),  # the admittance loop clips the spring force at 25 N (SPEC 4)
    }


def action_normalizer(config: AcpUmiftConfig) -> MinMaxNormalizer:
    """The model-space action chunk's normaliser (positions, stiffness, width, force min-max)."""
    return MinMaxNormalizer(_dimension_kinds(config.model_action_names), _fallback_bounds(config))


def action_loss_weights(config: AcpUmiftConfig) -> Tensor:
    """Per model-space action dimension weights of the denoising loss, with mean 1 (so a weighted mean)."""
    weights = torch.tensor(
        [config.reference_loss_weight if name in UF.REFERENCE_POSE_NAMES else 1.0 for name in config.model_action_names]
    )
    return weights / weights.mean()


def pose_history_normalizer(config: AcpUmiftConfig) -> MinMaxNormalizer:
    """The past poses' normaliser (relative to the current pose; positions min-max, rotation rows as they are).

    Raw, a step's displacement is a hundredth of a metre beside features of order one, and the
    network ignores it; UMI likewise range-normalises its relative pose observations.
    """
    kinds = (["position"] * 3 + ["rotation"] * 6) * config.n_obs_steps
    # Until the dataset's bounds are set, [-1, 1] maps positions to themselves: a checkpoint saved
    # before this normaliser existed loads without its bounds and sees the raw metres it trained on.
    return MinMaxNormalizer(kinds, {"position": (-1.0, 1.0), "rotation": (-1.0, 1.0)})


def _episode_rows(episode: np.ndarray, frame: np.ndarray, offsets: np.ndarray, max_anchors: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sort order, anchor rows and their ``offsets`` rows clamped to the episode (as LeRobot pads)."""
    order = np.lexsort((frame, episode))
    episode = episode[order]
    starts = np.r_[0, np.flatnonzero(np.diff(episode)) + 1]
    stops = np.r_[starts[1:], episode.size]
    anchors, windows = [], []
    for start, stop in zip(starts, stops):
        rows = np.arange(start, stop)
        anchors.append(rows)
        windows.append(np.clip(rows[:, None] + offsets[None], start, stop - 1))
    anchor, window = np.concatenate(anchors), np.concatenate(windows)
    if anchor.size > max_anchors:
        pick = np.random.default_rng(0).choice(anchor.size, max_anchors, replace=False)
        anchor, window = anchor[pick], window[pick]
    return order, anchor, window


def relative_pose_history_bounds(
    config: AcpUmiftConfig, state: np.ndarray, episode: np.ndarray, frame: np.ndarray, max_anchors: int = 20000
) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of the flattened past poses (relative to each anchor's current pose) training will see."""
    order, anchor, window = _episode_rows(episode, frame, np.asarray(config.observation_delta_indices), max_anchors)
    state = state[order]
    with torch.no_grad():
        poses = torch.as_tensor(state[window, :9], dtype=torch.float64)
        relative = relative_pose9(pose9_to_matrix(poses[:, -1]), poses).flatten(1).numpy()
    return relative.min(axis=0), relative.max(axis=0)


def relative_action_bounds(
    config: AcpUmiftConfig, action: np.ndarray, state: np.ndarray, episode: np.ndarray, frame: np.ndarray, max_anchors: int = 20000
) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of every model-space action dimension over the chunks training will see.

    Each frame is an anchor (the current pose at the last observation step); its chunk is the actions
    at ``action_delta_indices``, clamped to the episode as LeRobot pads them.
    """
    order, anchor, chunk = _episode_rows(episode, frame, np.asarray(config.action_delta_indices), max_anchors)
    action, state = action[order], state[order]
    with torch.no_grad():
        world_T_current = pose9_to_matrix(torch.as_tensor(state[anchor, :9], dtype=torch.float64))
        model = dataset_action_to_model(
            torch.as_tensor(action[chunk], dtype=torch.float64), world_T_current, config.variant, config.virtual_target_encoding
        )
    flat = model.reshape(-1, model.shape[-1]).numpy()
    return flat.min(axis=0), flat.max(axis=0)


def check_stiffness_labels_in_range(config: AcpUmiftConfig, low: np.ndarray, high: np.ndarray) -> None:
    """Refuse a dataset whose stiffness labels leave the range the policy clips its outputs to.

    Labels made with other constants (``umift label --k-max 5000``, the ACP paper's) would be
    learnt, then clipped at inference without a word, and the commanded force would come out wrong.
    """
    kinds = _dimension_kinds(config.model_action_names)
    for index in (i for i, kind in enumerate(kinds) if kind == "stiffness"):
        lowest, highest = float(low[index]), float(high[index])
        if lowest < config.k_min_n_per_m - 1e-3 or highest > config.k_max_n_per_m + 1e-3:
            raise ValueError(
                f"the dataset's stiffness labels span [{lowest:g}, {highest:g}] N/m, outside the policy's "
                f"[{config.k_min_n_per_m:g}, {config.k_max_n_per_m:g}]: pass --policy.k_min_n_per_m={lowest:g} "
                f"--policy.k_max_n_per_m={highest:g} (the k_min / k_max the labels were made with)"
            )


def dataset_table_files(dataset_meta) -> list[Path]:
    """The dataset's ``data/*/*.parquet`` tables, fetched from the Hub where only its metadata is local.

    ``--dataset.streaming=true`` keeps nothing but ``meta/`` on disk; the action and pose-history
    bounds need every frame's action and state, so the tables (no videos) are downloaded once into
    the Hugging Face cache. Raises, naming the fix, where neither is possible: without the tables
    the policy would normalise with placeholder bounds, far wider than any demonstration's chunks.
    """
    root = Path(getattr(dataset_meta, "root", ""))
    files = sorted((root / "data").glob("*/*.parquet"))
    repo_id = getattr(dataset_meta, "repo_id", None)
    if files or not repo_id:
        return files
    from huggingface_hub import snapshot_download

    pattern = "data/*/*.parquet"
    try:
        path = snapshot_download(repo_id, repo_type="dataset", revision=getattr(dataset_meta, "revision", None), allow_patterns=[pattern])
    except Exception as error:  # offline, unknown repo, no access: all end here, with the cause
        raise ValueError(
            f"acp_umift takes its action and pose-history bounds from the dataset's frames, but {root / 'data'} holds "
            f"no {pattern} and they could not be fetched from the Hub for {repo_id!r} ({type(error).__name__}: {error}). "
            f"Download them (`huggingface-cli download --repo-type dataset {repo_id} --include '{pattern}'`, online), "
            "or point --dataset.root at a full local copy"
        ) from None
    files = sorted((Path(path) / "data").glob("*/*.parquet"))
    if not files:
        raise ValueError(f"the Hub dataset {repo_id!r} has no {pattern}: is it a LeRobot v3 dataset?")
    return files


def _read_dataset_columns(dataset_meta) -> dict[str, np.ndarray] | None:
    import pandas as pd

    files = dataset_table_files(dataset_meta)
    if not files:
        return None
    columns = ["action", OBS_STATE, "episode_index", "frame_index"]
    frames = pd.concat([pd.read_parquet(f, columns=columns) for f in files], ignore_index=True)
    return {
        "action": np.stack(frames["action"].to_numpy()).astype(np.float64),
        "state": np.stack(frames[OBS_STATE].to_numpy()).astype(np.float64),
        "episode": frames["episode_index"].to_numpy(),
        "frame": frames["frame_index"].to_numpy(),
    }


class ImageEncoder(nn.Module):
    """A timm backbone over one image stream: crop (random in training) + resize, normalise, then one
    feature vector: the backbone's pooled/CLS feature, or a spatial soft-argmax over a stage's map,
    standardised across the batch where ``image_feature_norm`` is ``batch``."""

    def __init__(self, config: AcpUmiftConfig):
        super().__init__()
        import timm

        kwargs = {"img_size": config.image_size} if config.vision_backbone.startswith(("vit", "deit", "eva")) else {}
        if config.vision_pool == "spatial_softmax":
            kwargs.update(features_only=True, out_indices=(config.vision_feature_stage,))
        else:
            kwargs["num_classes"] = 0
        # A checkpoint being loaded overwrites every weight: downloading the pretrained ones first would
        # only make an offline machine (the robot's computer) unable to load it.
        pretrained = config.pretrained_backbone and not _LOADING_CHECKPOINT.get()
        try:
            self.backbone = timm.create_model(config.vision_backbone, pretrained=pretrained, **kwargs)
        except Exception as error:  # download or name failure: say how to run offline
            raise RuntimeError(
                f"could not create timm backbone {config.vision_backbone!r} (pretrained={pretrained}, "
                f"vision_pool={config.vision_pool!r}): {error}. Offline, pass --policy.pretrained_backbone=false; "
                "see timm.list_models() for names; --policy.vision_pool=spatial_softmax needs a backbone with "
                "features_only support (e.g. test_convnext, resnet18)."
            ) from error
        data_config = timm.data.resolve_data_config({}, model=self.backbone)
        self.register_buffer("mean", torch.tensor(data_config["mean"]).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(data_config["std"]).view(1, 3, 1, 1), persistent=False)
        self.image_size = config.image_size
        self.crop_ratio = config.crop_ratio
        self.keypoints: nn.Module | None = None
        if config.vision_pool == "spatial_softmax":
            from lerobot.policies.diffusion.modeling_diffusion import SpatialSoftmax

            with torch.no_grad():
                feature_map = self.backbone(torch.zeros(1, 3, config.image_size, config.image_size))[-1]
            self.keypoints = SpatialSoftmax(tuple(feature_map.shape[1:]), num_kp=config.spatial_softmax_keypoints)
            self.feature_dim = 2 * config.spatial_softmax_keypoints
        else:
            self.feature_dim = self.backbone.num_features
        # eps far below BatchNorm's 1e-5: keypoint spreads of 1e-3 (variance 1e-6) must come out at unit scale
        self.feature_norm = (
            nn.BatchNorm1d(self.feature_dim, eps=FEATURE_NORM_EPS) if config.image_feature_norm == "batch" else nn.Identity()
        )

    def crop_resize(self, images: Tensor, random: bool | None = None) -> Tensor:
        """(N, C, H, W) -> (N, C, S, S): random crop in training (or where ``random``), centre crop otherwise, then resize."""
        n, _, height, width = images.shape
        crop_h, crop_w = max(1, round(height * self.crop_ratio)), max(1, round(width * self.crop_ratio))
        if crop_h < height or crop_w < width:
            if self.training if random is None else random:
                top = torch.randint(0, height - crop_h + 1, (n,)).tolist()
                left = torch.randint(0, width - crop_w + 1, (n,)).tolist()
                images = torch.stack(
                    [img[:, y : y + crop_h, x : x + crop_w] for img, y, x in zip(images, top, left, strict=True)]
                )
            else:
                top, left = (height - crop_h) // 2, (width - crop_w) // 2
                images = images[:, :, top : top + crop_h, left : left + crop_w]
        if images.shape[-2:] != (self.image_size, self.image_size):
            images = F.interpolate(images, size=(self.image_size, self.image_size), mode="bilinear", align_corners=False)
        return images

    def forward(self, images: Tensor) -> Tensor:
        """(N, 3, H, W) in [0, 1] -> (N, feature_dim)."""
        return self.encode_cropped(self.crop_resize(images))

    def encode_cropped(self, images: Tensor) -> Tensor:
        """Features of images already cropped and resized by :meth:`crop_resize`."""
        features = self.backbone((images - self.mean) / self.std)
        if self.keypoints is not None:
            features = self.keypoints(features[-1]).flatten(1)
        if self.training and isinstance(self.feature_norm, nn.BatchNorm1d) and len(features) < 2:
            raise ValueError(
                "--policy.image_feature_norm=batch standardises over the batch and needs at least 2 images a batch "
                "in training: raise --batch_size, or use --policy.image_feature_norm=none"
            )
        return self.feature_norm(features)


def color_jitter(images: Tensor, amplitude: float) -> Tensor:
    """Random brightness, contrast and saturation per image (N, 3, H, W) in [0, 1]."""
    if amplitude <= 0:
        return images
    n = images.shape[0]

    def factor() -> Tensor:
        return (1.0 + amplitude * (2.0 * torch.rand(n, 1, 1, 1, device=images.device) - 1.0)).to(images.dtype)

    images = images * factor()
    mean = images.mean(dim=(1, 2, 3), keepdim=True)
    images = (images - mean) * factor() + mean
    gray = (0.299 * images[:, 0:1] + 0.587 * images[:, 1:2] + 0.114 * images[:, 2:3])
    images = (images - gray) * factor() + gray
    return images.clamp(0.0, 1.0)


class CausalForceEncoder(nn.Module):
    """One finger's wrench window (N, T, 6) -> (N, d): kernel-2 stride-2 convolutions, so each output
    depends only on samples at or before it; the token is the latest output."""

    def __init__(self, channels: tuple[int, ...], d_model: int):
        super().__init__()
        sizes = (6,) + tuple(channels) + (d_model,)
        layers: list[nn.Module] = []
        for i, (c_in, c_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
            layers.append(nn.Conv1d(c_in, c_out, kernel_size=2, stride=2))
            if i < len(sizes) - 2:
                layers.append(nn.Mish())
        self.net = nn.Sequential(*layers)

    def forward(self, window: Tensor) -> Tensor:
        return self.net(window.transpose(1, 2))[..., -1]


@dataclass(frozen=True)
class _UnetSettings:
    """The subset of DiffusionConfig that ``DiffusionConditionalUnet1d`` reads."""

    action_feature: PolicyFeature
    down_dims: tuple[int, ...]
    kernel_size: int
    n_groups: int
    diffusion_step_embed_dim: int
    use_film_scale_modulation: bool
    gradient_checkpointing: bool


class AcpUmiftModel(nn.Module):
    """Encoders, fusion, diffusion head and scheduler; inputs and outputs in physical units."""

    def __init__(self, config: AcpUmiftConfig):
        super().__init__()
        from diffusers.schedulers.scheduling_ddim import DDIMScheduler

        self.config = config
        self.action_dim = len(config.model_action_names)
        self.rgb_encoder = ImageEncoder(config)
        self.depth_encoder = ImageEncoder(config)
        feature_dim = self.rgb_encoder.feature_dim
        self.rgb_proj = nn.Linear(feature_dim, config.d_model) if feature_dim != config.d_model else nn.Identity()
        self.depth_proj = nn.Linear(feature_dim, config.d_model) if feature_dim != config.d_model else nn.Identity()
        n_tokens = 2 * config.n_obs_steps
        if config.uses_wrench:
            self.force_encoders = nn.ModuleList(
                [CausalForceEncoder(config.force_conv_channels, config.d_model) for _ in UF.FINGERS]
            )
            n_tokens += len(UF.FINGERS)
        self.n_tokens = n_tokens
        self.position_embedding = nn.Parameter(torch.zeros(1, n_tokens, config.d_model))
        nn.init.normal_(self.position_embedding, std=0.02)
        self.fusion = nn.TransformerEncoderLayer(
            config.d_model,
            config.n_heads,
            dim_feedforward=config.dim_feedforward,
            dropout=config.fusion_dropout,
            batch_first=True,
        )
        self.obs_proj = nn.Linear(n_tokens * config.d_model, config.obs_feature_dim)
        self.action_normalizer = action_normalizer(config)
        self.register_buffer("loss_weights", action_loss_weights(config), persistent=False)
        self.pose_history_normalizer = pose_history_normalizer(config)
        # How many weight-average updates the weights have had: saved with them, so a resumed
        # training continues the EMA warm-up where it stopped instead of starting it again.
        self.register_buffer("ema_update_count", torch.zeros((), dtype=torch.long))
        unet_settings = _UnetSettings(
            action_feature=PolicyFeature(type=FeatureType.ACTION, shape=(self.action_dim,)),
            down_dims=tuple(config.down_dims),
            kernel_size=config.kernel_size,
            n_groups=config.n_groups,
            diffusion_step_embed_dim=config.diffusion_step_embed_dim,
            use_film_scale_modulation=config.use_film_scale_modulation,
            gradient_checkpointing=config.gradient_checkpointing,
        )
        global_cond_dim = config.obs_feature_dim + config.n_obs_steps * 9
        self.unet = DiffusionConditionalUnet1d(unet_settings, global_cond_dim=global_cond_dim)
        self.noise_scheduler = DDIMScheduler(
            num_train_timesteps=config.num_train_timesteps,
            beta_start=config.beta_start,
            beta_end=config.beta_end,
            beta_schedule=config.beta_schedule,
            clip_sample=config.clip_sample,
            clip_sample_range=config.clip_sample_range,
            prediction_type=config.prediction_type,
        )
        self.depth_scale_to_m = DEPTH_UNITS[config.depth_unit]

    def backbone_parameters(self) -> list[nn.Parameter]:
        """Parameters of the two image encoders (trained at the lower backbone learning rate).

        The whole encoders, the soft-argmax keypoint layer and feature norm on top of a backbone
        included: moving those to the base group would change the optimiser's parameter groups, and
        ``lerobot-train --resume=true`` could no longer load the optimiser state of a checkpoint
        trained before (LeRobot matches the groups' lengths).
        """
        return list(self.rgb_encoder.parameters()) + list(self.depth_encoder.parameters())

    def depth_to_image(self, depth: Tensor) -> Tensor:
        """(N, 1, H, W) depth in the dataset's unit -> (N, 3, H, W) in [0, 1], clipped at ``depth_clip_m``.

        Raises where the farthest pixel is implausible in ``depth_unit`` (a view in metres read as
        millimetres is all within 2 cm, one in millimetres read as metres reaches past 100 m): the
        clip would turn either into a blank image without a word.
        """
        metres = depth * self.depth_scale_to_m
        peak = float(metres.amax()) if metres.numel() else 0.0
        low, high = PLAUSIBLE_FARTHEST_DEPTH_M
        if peak > 0.0 and not low <= peak <= high:
            unit = self.config.depth_unit
            other = "m" if unit == "mm" else "mm"
            raise ValueError(
                f"the depth images' farthest pixel is {peak:g} m read as {unit}, which no camera view is: the depth "
                f"arrives in {other}. Set --policy.depth_unit={other}, or read the dataset in {unit} "
                f"(--dataset.depth_output_unit={unit}; LeRobot decodes depth to mm by default)"
            )
        scaled = metres.clamp(0.0, self.config.depth_clip_m) / self.config.depth_clip_m
        return scaled.expand(-1, 3, -1, -1)

    def global_conditioning(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """Fused observation feature + relative past poses, and the current pose ``world_T_current`` (B, 4, 4)."""
        state = batch[OBS_STATE]
        batch_size, n_obs = state.shape[:2]
        rgb = batch[UF.RGB_KEY].flatten(0, 1)
        depth = self.depth_to_image(batch[UF.DEPTH_KEY].flatten(0, 1))
        if self.training:
            rgb = color_jitter(rgb, self.config.color_jitter)
        rgb_tokens = self.rgb_proj(self.rgb_encoder(rgb)).view(batch_size, n_obs, -1)
        depth_tokens = self.depth_proj(self.depth_encoder(depth)).view(batch_size, n_obs, -1)
        tokens = [depth_tokens, rgb_tokens]
        if self.config.uses_wrench:
            window = batch[UF.WRENCH_WINDOW_KEY][:, -1]  # the latest window covers the recent past
            fingers = [window[..., 0:6], window[..., 6:12]]
            tokens.append(torch.stack([enc(w) for enc, w in zip(self.force_encoders, fingers, strict=True)], dim=1))
        tokens = torch.cat(tokens, dim=1) + self.position_embedding
        fused = self.obs_proj(self.fusion(tokens).flatten(1))
        with torch.autocast(device_type=state.device.type, enabled=False):  # poses stay fp32 under any autocast
            state = state.float()
            world_T_current = pose9_to_matrix(state[:, -1, :9])
            past_poses = self.pose_history_normalizer.normalize(relative_pose9(world_T_current, state[..., :9]).flatten(1))
        return torch.cat([fused.float(), past_poses], dim=-1), world_T_current

    def compute_loss(self, batch: dict[str, Tensor], reduction: str = "mean") -> Tensor:
        """The weighted denoising loss: a scalar (``mean``) or one value per sample (``none``, shape (B,))."""
        global_cond, world_T_current = self._conditioning(batch)
        with torch.autocast(device_type=global_cond.device.type, enabled=False):
            relative = dataset_action_to_model(
                batch[ACTION].float(), world_T_current, self.config.variant, self.config.virtual_target_encoding
            )
            target = self.action_normalizer.normalize(relative)
        noise = torch.randn_like(target)
        timesteps = torch.randint(0, self.config.num_train_timesteps, (target.shape[0],), device=target.device).long()
        noisy = self.noise_scheduler.add_noise(target, noise, timesteps)
        with self._unet_precision(target.device.type):
            prediction = self.unet(noisy, timesteps, global_cond=global_cond).float()
        truth = noise if self.config.prediction_type == "epsilon" else target
        loss = F.mse_loss(prediction, truth, reduction="none") * self.loss_weights
        per_sample = reduction == "none"
        if self.config.do_mask_loss_for_padding and "action_is_pad" in batch:
            mask = (~batch["action_is_pad"]).unsqueeze(-1)
            dims = (1, 2) if per_sample else None
            return (loss * mask).sum(dim=dims) / (mask.sum(dim=dims) * loss.shape[-1]).clamp_min(1)
        return loss.mean(dim=(1, 2)) if per_sample else loss.mean()

    def _encoder_precision(self, device_type: str):
        """bf16 autocast for the encoders and fusion under ``use_amp`` (matmul-bound: AMX makes ViT-B/32 ~3x faster)."""
        return torch.autocast(device_type=device_type, dtype=torch.bfloat16, enabled=self.config.use_amp)

    def _unet_precision(self, device_type: str):
        """The UNet stays fp32 on CPU, even inside a caller's autocast: its bf16 Conv1d path measured ~5x slower."""
        if device_type == "cpu":
            return torch.autocast(device_type="cpu", enabled=False)
        return torch.autocast(device_type=device_type, dtype=torch.bfloat16, enabled=self.config.use_amp)

    def _conditioning(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        with self._encoder_precision(batch[OBS_STATE].device.type):
            global_cond, world_T_current = self.global_conditioning(batch)
        return global_cond.float(), world_T_current.float()

    @torch.no_grad()
    def generate_actions(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """The executed part of the chunk, (B, n_action_steps, 21), absolute, in physical units."""
        device_type = batch[OBS_STATE].device.type
        global_cond, world_T_current = self._conditioning(batch)
        batch_size = global_cond.shape[0]
        sample = (
            noise.to(global_cond.device, torch.float32)
            if noise is not None
            else torch.randn(batch_size, self.config.horizon, self.action_dim, device=global_cond.device)
        )
        self.noise_scheduler.set_timesteps(self.config.num_inference_steps)
        with self._unet_precision(device_type):
            for t in self.noise_scheduler.timesteps:
                timestep = torch.full((batch_size,), t, dtype=torch.long, device=sample.device)
                output = self.unet(sample, timestep, global_cond=global_cond).float()
                sample = self.noise_scheduler.step(output, t, sample).prev_sample
        start = self.config.n_obs_steps - 1 + self.config.action_lead_steps
        with torch.autocast(device_type=device_type, enabled=False):
            chunk = self.action_normalizer.unnormalize(sample[:, start : start + self.config.n_action_steps].float())
            return model_action_to_absolute(
                chunk,
                world_T_current,
                self.config.variant,
                self.config.stiff_n_per_m,
                (self.config.k_min_n_per_m, self.config.k_max_n_per_m),
                self.config.virtual_target_encoding,
            )


def with_time_axis(batch: dict[str, Tensor]) -> dict[str, Tensor]:
    """Give single-step observations a time axis: (B, ...) -> (B, 1, ...)."""
    ndim = {OBS_STATE: 3, UF.RGB_KEY: 5, UF.DEPTH_KEY: 5, UF.WRENCH_WINDOW_KEY: 4}
    return {k: (v.unsqueeze(1) if k in ndim and v.ndim == ndim[k] - 1 else v) for k, v in batch.items()}


TRAINED_WEIGHTS_FILE = "acp_umift_trained_weights.safetensors"
"""The optimised weights an EMA policy's average follows, kept in a checkpoint's ``training_state`` for a resume."""


def checkpoint_training_state_dir(pretrained_dir: Path) -> Path | None:
    """``<step>/training_state`` when ``pretrained_dir`` is ``checkpoints/<step>/pretrained_model`` of lerobot-train, else None."""
    from lerobot.utils.constants import CHECKPOINTS_DIR, PRETRAINED_MODEL_DIR, TRAINING_STATE_DIR

    pretrained_dir = Path(pretrained_dir)
    step_dir = pretrained_dir.parent
    if pretrained_dir.name != PRETRAINED_MODEL_DIR or step_dir.parent.name != CHECKPOINTS_DIR:
        return None
    return step_dir / TRAINING_STATE_DIR


def check_image_size(config: AcpUmiftConfig, rgb: Tensor) -> None:
    """Refuse camera images of another size than the policy's training images, naming the flags that set it."""
    trained = config.input_features.get(UF.RGB_KEY)
    if trained is None:
        return
    height, width = trained.shape[-2:]
    if tuple(rgb.shape[-2:]) != (height, width):
        raise ValueError(
            f"acp_umift was trained on {height}x{width} images and is given {rgb.shape[-2]}x{rgb.shape[-1]}: give it "
            f"the training size (lerobot-eval: --env.observation_height={height} --env.observation_width={width}; "
            f"umift deploy: --robot.image_height={height} --robot.image_width={width}; umift rollout reads it from "
            "the checkpoint)"
        )


class AcpUmiftPolicy(PreTrainedPolicy):
    """ACP (and its DP baselines): observations in, the 21-D absolute action the compliance controllers execute out."""

    config_class = AcpUmiftConfig
    name = "acp_umift"

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *args, **kwargs):
        """LeRobot's loader, with the backbones built untrained: the checkpoint holds their weights."""
        token = _LOADING_CHECKPOINT.set(True)
        try:
            return super().from_pretrained(pretrained_name_or_path, *args, **kwargs)
        finally:
            _LOADING_CHECKPOINT.reset(token)

    def __init__(self, config: AcpUmiftConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.model = AcpUmiftModel(config)
        if dataset_meta is not None:
            config.dataset_fps = float(dataset_meta.fps)
            config.dataset_tasks = [str(task) for task in dataset_meta.tasks.index] if dataset_meta.tasks is not None else []
            columns = _read_dataset_columns(dataset_meta)
            if columns is not None:
                low, high = relative_action_bounds(config, columns["action"], columns["state"], columns["episode"], columns["frame"])
                check_stiffness_labels_in_range(config, low, high)
                self.model.action_normalizer.set_bounds(low, high)
                low, high = relative_pose_history_bounds(config, columns["state"], columns["episode"], columns["frame"])
                self.model.pose_history_normalizer.set_bounds(low, high)
        # The weight average the policy acts with (and checkpoints store); never optimised.
        self.ema_model: AcpUmiftModel | None = None
        if config.use_ema:
            self.ema_model = copy.deepcopy(self.model).requires_grad_(False)
        self._queues: dict[str, deque] = {}
        # select_action refuses cameras of another size than the training images (the model would resize
        # them silently); a caller that means it (umift rollout --image-size) sets this.
        self.accepts_other_image_sizes = False
        self._warned_of_task = False
        self.reset()

    def _warn_of_another_task(self, tasks) -> None:
        """Say once when the policy is asked for a task its training data did not hold."""
        if self._warned_of_task or not self.config.dataset_tasks or not tasks:
            return
        asked = [tasks] if isinstance(tasks, str) else list(tasks)
        others = sorted({task for task in asked if task and task not in self.config.dataset_tasks})
        if others:
            self._warned_of_task = True
            logger.warning("acp_umift was trained on the task(s) %s and is asked for %s: is this the task it was trained for?",
                           self.config.dataset_tasks, others)

    def set_action_bounds(self, low: np.ndarray, high: np.ndarray) -> None:
        """Min-max bounds of the model-space action (see ``MinMaxNormalizer.set_bounds``), for both weight sets."""
        for model in (self.model, self.ema_model):
            if model is not None:
                model.action_normalizer.set_bounds(low, high)

    @property
    def acting_model(self) -> AcpUmiftModel:
        """The model inference runs: the weight average when EMA is on, else the trained weights."""
        return self.ema_model if self.ema_model is not None else self.model

    @property
    def ema_updates(self) -> int:
        """Weight-average updates so far, counted across resumed trainings (0 without EMA)."""
        return int(self.model.ema_update_count) if self.ema_model is not None else 0

    def update(self) -> None:
        """After each optimiser step (``lerobot-train`` calls it): move the weight average towards the weights.

        A ``lerobot-train`` checkpoint holds both (the average as the model, the trained weights in its
        ``training_state``), so ``--resume=true`` goes on exactly; the average's warm-up goes on from its
        saved update count.
        """
        if self.ema_model is None:
            return
        self.model.ema_update_count += 1
        update_average(self.ema_model, self.model, self.config.ema_schedule.decay(self.ema_updates))

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        """A pretrained model holds one set of weights, ``model.*``: the weight average when EMA is on.

        Inside a ``lerobot-train`` checkpoint (``checkpoints/<step>/pretrained_model``) the trained weights
        the average follows go to the checkpoint's ``training_state`` as well, so that ``--resume=true``
        goes on optimising them rather than the average (a pushed or copied ``pretrained_model`` does not
        carry them).
        """
        from safetensors.torch import save_file

        from huggingface_hub.constants import SAFETENSORS_SINGLE_FILE

        self.config._save_pretrained(save_directory)
        state = state_dict if state_dict is not None else self.state_dict()
        trained = {k: v for k, v in state.items() if k.startswith("model.")}
        weights = trained
        if self.ema_model is not None:
            average = {k: v for k, v in state.items() if k.startswith("ema_model.")}
            weights = {k: average.get("ema_" + k, v) for k, v in trained.items()}
            training_state = checkpoint_training_state_dir(Path(save_directory))
            if training_state is not None:
                training_state.mkdir(parents=True, exist_ok=True)
                save_file(
                    {k: v.detach().contiguous().cpu() for k, v in trained.items()}, str(training_state / TRAINED_WEIGHTS_FILE)
                )
        save_file({k: v.detach().contiguous().cpu() for k, v in weights.items()}, str(Path(save_directory) / SAFETENSORS_SINGLE_FILE))

    @classmethod
    def _load_as_safetensor(cls, model: AcpUmiftPolicy, model_file: str, map_location: str, strict: bool) -> AcpUmiftPolicy:
        """Load ``model.*``; the weight average (when on) starts from the same weights."""
        from safetensors.torch import load_file

        state = load_file(model_file, device="cpu")
        weights = {k.removeprefix("model."): v for k, v in state.items() if k.startswith("model.")}
        unknown = sorted(k for k in state if not k.startswith("model."))
        if unknown:
            logger.warning("acp_umift checkpoint %s: ignoring unexpected tensors %s", model_file, unknown[:5])
        result = model.model.load_state_dict(weights, strict=False)
        # Checkpoints from before the pose-history normaliser lack its bounds; its identity fallback
        # feeds them the raw poses they were trained on. Anything else missing is an error.
        missing = [k for k in result.missing_keys if not k.startswith("pose_history_normalizer.") and k != "ema_update_count"]
        if missing or result.unexpected_keys:
            raise RuntimeError(
                f"acp_umift checkpoint {model_file} does not match this policy: missing {missing[:5]}, "
                f"unexpected {result.unexpected_keys[:5]}. Was it trained with other --policy.* flags?"
            )
        if any(k.startswith("pose_history_normalizer.") for k in result.missing_keys):
            logger.info("acp_umift checkpoint %s predates the pose-history normaliser: past poses stay raw", model_file)
        if "ema_update_count" in result.missing_keys:
            logger.info("acp_umift checkpoint %s predates the saved EMA update count: a resumed average warms up again", model_file)
        if model.ema_model is not None:
            model.ema_model.load_state_dict(model.model.state_dict())
            training_state = checkpoint_training_state_dir(Path(model_file).parent)
            if training_state is not None and (training_state / TRAINED_WEIGHTS_FILE).is_file():
                # a lerobot-train checkpoint: the optimised weights go on from where they were, the
                # average from the saved average (a checkpoint written before these were kept: both
                # start from the average)
                trained = load_file(str(training_state / TRAINED_WEIGHTS_FILE), device="cpu")
                model.model.load_state_dict({k.removeprefix("model."): v for k, v in trained.items()}, strict=False)
        return model

    def get_optim_params(self) -> list[dict]:
        """Every trained parameter, in two groups: the image backbones at the backbone rate, the rest at the base rate."""
        backbone = {id(p) for p in self.model.backbone_parameters()}
        rest = [p for p in self.model.parameters() if id(p) not in backbone]
        return [
            {"params": rest},
            {"params": self.model.backbone_parameters(), "lr": self.config.optimizer_backbone_lr},
        ]

    def reset(self) -> None:
        """Clear the observation and action queues; call on env reset."""
        keys = [OBS_STATE, UF.RGB_KEY, UF.DEPTH_KEY] + ([UF.WRENCH_WINDOW_KEY] if self.config.uses_wrench else [])
        self._queues = {key: deque(maxlen=self.config.n_obs_steps) for key in keys}
        self._queues[ACTION] = deque(maxlen=self.config.n_action_steps)
        # The stacked observation of the latest re-plan, (B, n_obs_steps, ...) per key; None before the first.
        self.last_plan_observation: dict[str, Tensor] | None = None

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Diffusion loss on a training batch; ``reduction="none"`` gives one loss per sample
        (``lerobot-train --sample_weighting...`` weights them)."""
        if reduction not in ("mean", "none"):
            raise ValueError(f"acp_umift forward(reduction=...) must be 'mean' or 'none', got {reduction!r}")
        loss = self.model.compute_loss(with_time_axis(batch), reduction)
        return loss, {"loss": loss.mean().item()}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """(B, n_action_steps, 21) absolute actions, from the queued observations (or the batch if none)."""
        if any(len(q) for k, q in self._queues.items() if k != ACTION):
            obs = {k: torch.stack(list(q), dim=1) for k, q in self._queues.items() if k != ACTION}
        else:
            obs = with_time_axis({k: batch[k] for k in self._queues if k in batch})
            if obs[OBS_STATE].shape[1] != self.config.n_obs_steps:
                raise ValueError(
                    f"predict_action_chunk needs {self.config.n_obs_steps} observation steps, got {obs[OBS_STATE].shape[1]}"
                )
        return self.acting_model.generate_actions(obs, noise=noise)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """The next 21-D absolute action (B, 21); re-plans every ``n_action_steps`` calls."""
        current = {k: batch[k] for k in self._queues if k != ACTION and k in batch}
        missing = [k for k in self._queues if k != ACTION and k not in current]
        if missing:
            raise KeyError(f"acp_umift.select_action is missing observation keys {missing}")
        if not self.accepts_other_image_sizes:
            check_image_size(self.config, current[UF.RGB_KEY])
        self._warn_of_another_task(batch.get("task"))
        window = current.get(UF.WRENCH_WINDOW_KEY)
        if window is not None and window.ndim == 2:
            current[UF.WRENCH_WINDOW_KEY] = window.unsqueeze(0)
        self._queues = populate_queues(self._queues, current)
        if not self._queues[ACTION]:
            obs = {k: torch.stack(list(q), dim=1) for k, q in self._queues.items() if k != ACTION}
            self.last_plan_observation = obs
            self._queues[ACTION].extend(self.acting_model.generate_actions(obs, noise=noise).transpose(0, 1))
        return self._queues[ACTION].popleft()
