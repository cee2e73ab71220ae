"""Configuration of the Adaptive Compliance Policy ``acp_umift`` (SPEC 6) and its two baselines."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.optim import AdamWConfig, DiffuserSchedulerConfig

from lerobot_umift import features as F
from lerobot_umift.config_refusals import logs_refusals
from lerobot_umift.control.stiffness import K_MAX_N_PER_M, K_MIN_N_PER_M

from .ema import EmaSchedule

NORMALIZATION_MAPPING = {
    "VISUAL": NormalizationMode.IDENTITY,
    "STATE": NormalizationMode.IDENTITY,
    "ENV": NormalizationMode.MEAN_STD,
    "ACTION": NormalizationMode.IDENTITY,
}


def wrench_window_feature(feature: PolicyFeature) -> PolicyFeature:
    """The wrench window's policy feature, typed ENV: the one input the processor standardises."""
    return PolicyFeature(type=FeatureType.ENV, shape=tuple(feature.shape))

VARIANTS = ("acp", "dp_force", "dp")
DEPTH_UNITS = {"mm": 1e-3, "m": 1.0}
VIRTUAL_TARGET_ENCODINGS = ("pose", "spring_force")
IMAGE_FEATURE_NORMS = ("none", "batch")
# The model-space names of the virtual target's position under virtual_target_encoding=spring_force.
SPRING_FORCE_NAMES = ("spring_force.fx", "spring_force.fy", "spring_force.fz")


# Backbone learning rate of the public code, for fine-tuning the pretrained CLIP ViT.
PRETRAINED_BACKBONE_LR = 3e-5


@PreTrainedConfig.register_subclass("acp_umift")
@logs_refusals
@dataclass
class AcpUmiftConfig(PreTrainedConfig):
    """Configuration of ``AcpUmiftPolicy``; defaults are the paper-size network (SPEC 6).

    Inputs (names from ``lerobot_umift.features``):
        - ``observation.state`` (22): TCP pose9 in the robot base frame, gripper width, both wrenches.
          Only its pose is used, as the last ``n_obs_steps`` poses relative to the current one.
        - ``observation.images.rgb`` (3, H, W) in [0, 1] and ``observation.images.depth`` (1, H, W) in
          ``depth_unit`` (LeRobot reads depth back in mm by default: ``--dataset.depth_output_unit``).
        - ``observation.wrench_window`` (32, 12): the last 32 samples of both fingers (not for ``dp``).
    Precision: ``--policy.use_amp=true`` runs the image encoders and fusion under bfloat16 autocast
    (training through LeRobot's accelerator, and inference); poses and, on CPU, the UNet stay fp32
    (its bf16 Conv1d path measured slower). It pays off for ViT-B/32 (AMX), not for tiny backbones.
    Small CPU configuration: ``umift demo --print-policy-flags`` prints it (``lerobot_umift.demo.
    CPU_POLICY_FLAGS`` says why each flag): a random-init tiny ConvNeXt read by a spatial soft-argmax
    at 96 px, d_model 128, UNet 32/64/128, 8 DDIM steps and the clean-chunk target
    (``prediction_type=sample``, which learns in hundreds of CPU steps what epsilon needs thousands for).
    Output: ``action`` as written by ``umift label`` (21-D, ``features.ACP_ACTION_NAMES``); the ``dp``
    variant also trains on a raw 10-D pose9 + width action. Whatever the variant, ``select_action``
    returns the 21-D ABSOLUTE action (poses in the base frame) that the env and robot execute:
        - ``acp``: the predicted reference and virtual poses, stiffness, width and grasp force;
        - ``dp_force``: predicts reference pose, width and grasp force; virtual = reference and
          stiffness = ``stiff_n_per_m`` (no compliance);
        - ``dp``: predicts reference pose and width; virtual = reference, stiffness = ``stiff_n_per_m``,
          grasp force 0 (the gripper tracks the width alone).

    Args:
        variant: ``acp`` (default), ``dp_force`` or ``dp`` (SPEC 6 baselines).
        n_obs_steps: observation frames fed to the network (SPEC 6: 2).
        horizon: predicted action steps (public 20, at 6 Hz); a multiple of ``2 ** (len(down_dims) - 1)``.
            Steps are dataset frames: at the recorder's 10 fps the 20 span 2 s, the paper's 3.3 s.
        n_action_steps: steps executed before re-planning (public 4: 0.4 s at 10 fps, 0.67 s at 6 Hz).
        action_lead_steps: the executed actions start this many steps after the current frame. The
            label of a frame is the pose recorded at that frame, which the robot already holds when the
            chunk arrives; executing it would stand still for a step at every re-plan (UMI likewise
            drops the actions not stamped in the future). 1 executes ``t+1 .. t+n_action_steps``.
        drop_n_last_frames: episode-end frames never sampled as training anchors. Default 0, as in
            UMI / ACP: every frame is an anchor and a chunk that runs past the end repeats the last
            action (hold still). LeRobot's diffusion policy drops ``horizon - n_action_steps -
            n_obs_steps + 1`` frames, which for 2-4 s demonstrations would hide the whole contact
            phase at their end from training.
        virtual_target_encoding: how the ``acp`` head predicts the virtual target's position (the
            21-D action it returns is the same either way). ``pose`` (SPEC 6): as a pose relative to
            the current one, like the reference. ``spring_force``: as the spring force the controller
            will command, ``k * (p_virtual - p_reference)`` in the current TCP frame (N; the labels'
            smoothed contact force, SPEC 5), decoded as ``p_reference + force / k``. A denoiser that
            settles near the mean of a chunk whose contact starts at different times averages ``k``
            and the offset separately under ``pose``, and the mean of ``k_max`` (offset 0) and ``k_min``
            (full offset) times half the offset asks for several times the labels' force; under
            ``spring_force`` the averaged force is still a force of the labels' size.
        vision_backbone: timm model name of the RGB and depth encoders (separate weights).
        pretrained_backbone: load the backbone's pretrained weights (a download); false for offline/CPU.
        image_size: side of the square image fed to the backbone after crop and resize.
        vision_pool: how an image becomes one token. ``backbone`` (SPEC 6): the backbone's own pooled
            feature (the CLS token of a ViT). ``spatial_softmax``: the feature map of stage
            ``vision_feature_stage`` through a spatial soft-argmax (LeRobot's ``SpatialSoftmax``, as in
            Diffusion Policy), ``spatial_softmax_keypoints`` image points -> 2 x that many features;
            it keeps where things are in the image, which a pooled vector of a small random-init
            network mostly loses. Needs a backbone timm can build with ``features_only``.
        vision_feature_stage: backbone stage (timm ``out_indices``) whose map the soft-argmax reads.
        spatial_softmax_keypoints: keypoints of the soft-argmax.
        crop_ratio: random crop side fraction in training, centre crop at inference (SPEC 6: 0.95).
        image_feature_norm: what the image features pass through before the fusion. ``none`` (SPEC 6):
            nothing. ``batch``: a ``BatchNorm1d`` over each feature, so every feature reaches the head
            with unit spread across samples. A soft-argmax over a near-flat attention map returns
            keypoints that hardly move from scene to scene (the bulb's first frames: a spread of
            0.001 in image units, against 0.03 on wiping's): a linear readout still finds the scene
            in them, but the head receives a near-constant conditioning.
        color_jitter: brightness/contrast/saturation jitter amplitude on RGB in training (0 disables).
        depth_unit: unit of the depth images the policy receives, ``mm`` or ``m``.
        depth_clip_m: depth is clipped to [0, depth_clip_m] and scaled to [0, 1] (SPEC 6: 0.5 m).
        wrench_window_length: samples per finger in the force window (SPEC 6: 32).
        force_conv_channels: channels of the causal conv stack before the token size (6->16->...->128).
        d_model, n_heads, dim_feedforward, fusion_dropout: the fusion transformer layer (768, 8, 2048).
        obs_feature_dim: size of the fused observation feature (768).
        down_dims, kernel_size, n_groups, diffusion_step_embed_dim, use_film_scale_modulation:
            the conditional 1-D UNet (LeRobot's ``DiffusionConditionalUnet1d``).
        num_train_timesteps, beta_schedule, prediction_type, clip_sample, clip_sample_range,
            num_inference_steps: the DDIM scheduler (50, squaredcos_cap_v2, epsilon, 16 steps).
        reference_loss_weight: weight of the reference pose's 9 dimensions in the denoising loss,
            every other dimension weighing 1 (the loss stays a weighted mean). 1 is the paper's
            plain mean. The ``acp`` head predicts 21 dimensions, of which the reference positions
            are 3, against 3 of 11 for ``dp_force``; 4 gives them about the share they have there.
        stiff_n_per_m: stiffness the baselines emit (the stiff end of the label range).
        k_min_n_per_m, k_max_n_per_m: range stiffness outputs are clipped to.
        fallback_position_range_m: +- range of relative positions used for normalisation when the
            policy is built without a dataset (from a checkpoint it is loaded instead).
        dataset_fps: the frame rate of the training dataset, written at training (None: unknown); the
            horizon and executed steps are its frames, so ``umift deploy`` refuses another robot rate.
        dataset_tasks: the training dataset's task strings, written at training; ``select_action``
            warns once when it is asked for another task (a wiping policy evaluated on skewering).
        optimizer_lr, optimizer_weight_decay, optimizer_betas, scheduler_warmup_steps: AdamW and
            its cosine schedule (SPEC 6 public values).
        optimizer_backbone_lr: learning rate of the two image backbones. Unset, it is the public
            3e-5 for a pretrained backbone (fine-tuning CLIP) and ``optimizer_lr`` for a random-init
            one, which at 3e-5 would barely move in a CPU-length run.
        use_ema, ema_power, ema_max_decay: act with (and checkpoint) an exponential moving average of
            the weights, decay ``1 - (1 + step) ** -ema_power`` capped at ``ema_max_decay`` (SPEC 6: EMA).
            A resumed run continues from the averaged weights.
    """

    variant: str = "acp"
    n_obs_steps: int = 2
    horizon: int = 20
    n_action_steps: int = 4
    action_lead_steps: int = 1
    drop_n_last_frames: int = 0

    # Normalisation of the inputs done by the processor, by feature type. observation.state stays in
    # physical units (the pose is made relative inside the model) and the action is normalised inside
    # the model after the relative-pose conversion; only the wrench window is standardised here. It is
    # typed ENV (validate_features) so that the mapping says so whatever features and statistics
    # LeRobot hands the normaliser (lerobot-train --policy.path passes every dataset statistic);
    # see processor_acp_umift.
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=lambda: dict(NORMALIZATION_MAPPING))

    virtual_target_encoding: str = "pose"

    vision_backbone: str = "vit_base_patch32_clip_224.openai"
    pretrained_backbone: bool = True
    image_size: int = 224
    vision_pool: str = "backbone"
    vision_feature_stage: int = -1
    spatial_softmax_keypoints: int = 32
    crop_ratio: float = 0.95
    image_feature_norm: str = "none"
    color_jitter: float = 0.2
    depth_unit: str = "mm"
    depth_clip_m: float = 0.5

    wrench_window_length: int = F.WRENCH_WINDOW_LENGTH
    force_conv_channels: tuple[int, ...] = (16, 32, 64, 128)
    d_model: int = 768
    n_heads: int = 8
    dim_feedforward: int = 2048
    fusion_dropout: float = 0.0
    obs_feature_dim: int = 768

    down_dims: tuple[int, ...] = (256, 512, 1024)
    kernel_size: int = 5
    n_groups: int = 8
    diffusion_step_embed_dim: int = 128
    use_film_scale_modulation: bool = True
    gradient_checkpointing: bool = False

    num_train_timesteps: int = 50
    beta_schedule: str = "squaredcos_cap_v2"
    beta_start: float = 0.0001
    beta_end: float = 0.02
    prediction_type: str = "epsilon"
    clip_sample: bool = True
    clip_sample_range: float = 1.0
    num_inference_steps: int = 16
    do_mask_loss_for_padding: bool = False
    reference_loss_weight: float = 1.0

    stiff_n_per_m: float = K_MAX_N_PER_M
    k_min_n_per_m: float = K_MIN_N_PER_M
    k_max_n_per_m: float = K_MAX_N_PER_M
    fallback_position_range_m: float = 0.3
    dataset_fps: float | None = None
    dataset_tasks: list[str] = field(default_factory=list)

    optimizer_lr: float = 3e-4
    optimizer_backbone_lr: float | None = None
    optimizer_betas: tuple[float, float] = (0.95, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = 1e-6
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 2000
    use_ema: bool = True
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999

    def __post_init__(self) -> None:
        super().__post_init__()
        if "ENV" not in self.normalization_mapping:
            # A config saved before the wrench window was typed ENV standardised it as STATE.
            wrench_mode = self.normalization_mapping.get("STATE", NormalizationMode.MEAN_STD)
            self.normalization_mapping = {**self.normalization_mapping, "STATE": NormalizationMode.IDENTITY, "ENV": wrench_mode}
        if self.optimizer_backbone_lr is None:
            self.optimizer_backbone_lr = PRETRAINED_BACKBONE_LR if self.pretrained_backbone else self.optimizer_lr
        if self.optimizer_backbone_lr <= 0 or self.optimizer_lr <= 0:
            raise ValueError(
                f"AcpUmiftConfig.optimizer_lr ({self.optimizer_lr}) and optimizer_backbone_lr "
                f"({self.optimizer_backbone_lr}) must be positive"
            )
        try:
            self.ema_schedule  # noqa: B018 - validates the EMA settings
        except ValueError as error:
            raise ValueError(
                f"AcpUmiftConfig EMA settings are invalid ({error}): use --policy.ema_power > 0 and "
                "0 <= --policy.ema_max_decay < 1, or --policy.use_ema=false"
            ) from error
        if self.variant not in VARIANTS:
            raise ValueError(f"AcpUmiftConfig.variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.virtual_target_encoding not in VIRTUAL_TARGET_ENCODINGS:
            raise ValueError(
                f"AcpUmiftConfig.virtual_target_encoding must be one of {VIRTUAL_TARGET_ENCODINGS}, got "
                f"{self.virtual_target_encoding!r}: use --policy.virtual_target_encoding=pose (the paper's) or spring_force"
            )
        if self.depth_unit not in DEPTH_UNITS:
            raise ValueError(f"AcpUmiftConfig.depth_unit must be one of {tuple(DEPTH_UNITS)}, got {self.depth_unit!r}")
        for name in ("n_obs_steps", "horizon", "n_action_steps", "image_size", "d_model", "n_heads", "obs_feature_dim"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"AcpUmiftConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.action_lead_steps < 0:
            raise ValueError(f"AcpUmiftConfig.action_lead_steps must be >= 0, got {self.action_lead_steps}")
        executable = self.horizon - self.n_obs_steps + 1 - self.action_lead_steps
        if self.n_action_steps > executable:
            raise ValueError(
                f"AcpUmiftConfig.n_action_steps ({self.n_action_steps}) must be <= horizon - n_obs_steps + 1 - "
                f"action_lead_steps ({executable}): lower --policy.n_action_steps or raise --policy.horizon"
            )
        if self.drop_n_last_frames < 0:
            raise ValueError(f"AcpUmiftConfig.drop_n_last_frames must be >= 0, got {self.drop_n_last_frames}")
        factor = 2 ** (len(self.down_dims) - 1)
        if self.horizon % factor:
            raise ValueError(
                f"AcpUmiftConfig.horizon ({self.horizon}) must be a multiple of {factor} for down_dims={self.down_dims}"
            )
        if self.d_model % self.n_heads:
            raise ValueError(f"AcpUmiftConfig.d_model ({self.d_model}) must be divisible by n_heads ({self.n_heads})")
        if self.vision_pool not in ("backbone", "spatial_softmax"):
            raise ValueError(
                f"AcpUmiftConfig.vision_pool must be 'backbone' or 'spatial_softmax', got {self.vision_pool!r}"
            )
        if self.spatial_softmax_keypoints < 1:
            raise ValueError(
                f"AcpUmiftConfig.spatial_softmax_keypoints must be >= 1, got {self.spatial_softmax_keypoints}"
            )
        if self.image_feature_norm not in IMAGE_FEATURE_NORMS:
            raise ValueError(
                f"AcpUmiftConfig.image_feature_norm must be one of {IMAGE_FEATURE_NORMS}, got {self.image_feature_norm!r}"
            )
        if not 0 < self.crop_ratio <= 1:
            raise ValueError(f"AcpUmiftConfig.crop_ratio must be in (0, 1], got {self.crop_ratio}")
        if self.depth_clip_m <= 0:
            raise ValueError(f"AcpUmiftConfig.depth_clip_m must be positive, got {self.depth_clip_m}")
        if self.reference_loss_weight <= 0:
            raise ValueError(
                f"AcpUmiftConfig.reference_loss_weight must be positive, got {self.reference_loss_weight}: "
                "use 1 for the paper's plain mean over the action dimensions"
            )
        if self.prediction_type not in ("epsilon", "sample"):
            raise ValueError(f"AcpUmiftConfig.prediction_type must be 'epsilon' or 'sample', got {self.prediction_type!r}")
        if not 1 <= self.num_inference_steps <= self.num_train_timesteps:
            raise ValueError(
                f"AcpUmiftConfig.num_inference_steps must be in [1, num_train_timesteps={self.num_train_timesteps}], "
                f"got {self.num_inference_steps}"
            )
        if self.wrench_window_length < 2 ** (len(self.force_conv_channels) + 1):
            raise ValueError(
                f"AcpUmiftConfig.wrench_window_length ({self.wrench_window_length}) is too short for "
                f"{len(self.force_conv_channels) + 1} stride-2 convolutions"
            )
        if not self.k_min_n_per_m <= self.stiff_n_per_m <= self.k_max_n_per_m:
            raise ValueError(
                f"AcpUmiftConfig.stiff_n_per_m ({self.stiff_n_per_m}) must lie in [k_min_n_per_m, k_max_n_per_m]"
            )

    @property
    def ema_schedule(self) -> EmaSchedule:
        """Warm-up schedule of the weight average (raises on invalid settings)."""
        return EmaSchedule(power=self.ema_power, max_decay=self.ema_max_decay)

    @property
    def uses_wrench(self) -> bool:
        """Whether the network sees the force window (every variant but ``dp``)."""
        return self.variant != "dp"

    @property
    def model_action_names(self) -> tuple[str, ...]:
        """Names of the action dimensions the diffusion head predicts for this variant."""
        if self.variant == "acp":
            if self.virtual_target_encoding == "spring_force":
                # the virtual target's position becomes the spring force; its rotation rows stay
                tail = (F.STIFFNESS_NAME, F.ACTION_WIDTH_NAME, F.GRASP_FORCE_NAME)
                return F.REFERENCE_POSE_NAMES + SPRING_FORCE_NAMES + F.VIRTUAL_POSE_NAMES[3:] + tail
            return F.ACP_ACTION_NAMES
        if self.variant == "dp_force":
            return F.REFERENCE_POSE_NAMES + (F.ACTION_WIDTH_NAME, F.GRASP_FORCE_NAME)
        return F.REFERENCE_POSE_NAMES + (F.ACTION_WIDTH_NAME,)

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
        )

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)

    def validate_features(self) -> None:
        """Check the dataset/env features against the contract; mismatches fail here, at construction.

        Also types the wrench window ENV (LeRobot reads any ``observation.*`` key as STATE), so that
        the normalisation mapping standardises it and leaves ``observation.state`` alone.
        """
        if F.WRENCH_WINDOW_KEY in self.input_features:
            self.input_features[F.WRENCH_WINDOW_KEY] = wrench_window_feature(self.input_features[F.WRENCH_WINDOW_KEY])
        needed = ["observation.state", F.RGB_KEY, F.DEPTH_KEY] + ([F.WRENCH_WINDOW_KEY] if self.uses_wrench else [])
        missing = [key for key in needed if key not in self.input_features]
        if "action" not in self.output_features:
            missing.append("action")
        images = [key for key in missing if key in (F.RGB_KEY, F.DEPTH_KEY)]
        if images:
            raise ValueError(
                f"acp_umift ({self.variant}) reads RGB-D in every variant, DP included, and the dataset lacks {images}: "
                "record with the phone's depth (lerobot-record --robot.type=umi_ft_handheld), umift sim-record, or umift "
                "convert of sessions that hold phone/depth.npz (labelling does not add images)"
            )
        if missing:
            raise ValueError(
                f"acp_umift ({self.variant}) needs features {missing} that the dataset lacks: record with the UMI-FT "
                "recorder or the sim (features.py contract) and label it with `umift label SRC --root ... "
                "--output-repo-id ... --output-root ...`"
            )
        state = tuple(self.input_features["observation.state"].shape)
        if state != (F.STATE_DIM,):
            raise ValueError(
                f"observation.state must have shape ({F.STATE_DIM},) (features.STATE_NAMES), got {state}: a raw "
                "recording (wrench block flattened into the state) goes through `umift label` first"
            )
        rgb = tuple(self.input_features[F.RGB_KEY].shape)
        depth = tuple(self.input_features[F.DEPTH_KEY].shape)
        if len(rgb) != 3 or rgb[0] != 3 or len(depth) != 3 or depth[0] != 1 or rgb[1:] != depth[1:]:
            raise ValueError(
                f"{F.RGB_KEY} must be (3, H, W) and {F.DEPTH_KEY} (1, H, W) with the same H, W; got {rgb} and {depth}"
            )
        if self.uses_wrench:
            window = tuple(self.input_features[F.WRENCH_WINDOW_KEY].shape)
            if window != (self.wrench_window_length, 12):
                raise ValueError(
                    f"{F.WRENCH_WINDOW_KEY} must be ({self.wrench_window_length}, 12), got {window}: "
                    "set --policy.wrench_window_length to the recorded window"
                )
        action = tuple(self.output_features["action"].shape)
        allowed = [(F.ACP_ACTION_DIM,)] + ([(F.POSITION_ACTION_DIM,)] if self.variant == "dp" else [])
        if action not in allowed and self.pretrained_path is not None and action == (F.POSITION_ACTION_DIM,):
            raise ValueError(
                f"the env gives a {action[0]}-D position action and acp_umift ({self.variant}) acts with the 21-D ACP "
                "action: drop --env.action_mode=position (it is for policies with a 10-D position action)"
            )
        if action not in allowed:
            raise ValueError(
                f"action has shape {action}; acp_umift ({self.variant}) trains on {allowed}: label the dataset with "
                "`umift label` (21-D ACP action)"
            )

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1))

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(1 - self.n_obs_steps, 1 - self.n_obs_steps + self.horizon))

    @property
    def reward_delta_indices(self) -> None:
        return None
