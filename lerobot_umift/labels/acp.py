"""The ACP label rule of SPEC 5, pure numpy.

From the two finger wrenches summed at the TCP (tool frame) and smoothed with a centred moving
average, ``f = -w_tcp[:3]`` is the force the tool applies to the environment. Light contact means
stiff tracking of the recorded (reference) pose; firm contact means a soft spring whose virtual
target sits ``f / k`` beyond the reference, so that tracking it reproduces the demonstrated force.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_umift.control.fingers import FingerGeometry
from lerobot_umift.control.stiffness import K_MAX_N_PER_M, K_MIN_N_PER_M
from lerobot_umift.features import WRENCH_SAMPLE_RATE_HZ
from lerobot_umift.geometry import make_transform, matrix_to_pose9, pose9_to_matrix

# SPEC 5, UMI-FT public code.
F_LOW_N = 2.0
F_HIGH_N = 8.0
SMOOTHING_WINDOW_SAMPLES = 200


@dataclass(frozen=True)
class AcpLabelConfig:
    """Constants of the label rule (defaults: UMI-FT public code, SPEC 5; ACP paper code: 5000, 200, 0.5, 5).

    Args:
        k_max_n_per_m: stiffness below ``f_low_n`` (free motion).
        k_min_n_per_m: stiffness above ``f_high_n`` (firm contact).
        f_low_n, f_high_n: the force band over which stiffness falls linearly from k_max to k_min.
        smoothing_window_samples: centred moving-average window on the wrench stream.
        sample_rate_hz: rate of that stream; the window is converted to seconds with it so that a
            lower-rate fallback stream (per-frame wrenches) is smoothed over the same duration.
        geometry: where the finger sensors sit relative to the TCP.
    """

    k_max_n_per_m: float = K_MAX_N_PER_M
    k_min_n_per_m: float = K_MIN_N_PER_M
    f_low_n: float = F_LOW_N
    f_high_n: float = F_HIGH_N
    smoothing_window_samples: int = SMOOTHING_WINDOW_SAMPLES
    sample_rate_hz: float = WRENCH_SAMPLE_RATE_HZ
    geometry: FingerGeometry = field(default_factory=FingerGeometry)

    def __post_init__(self) -> None:
        for name in ("k_max_n_per_m", "k_min_n_per_m", "f_high_n", "sample_rate_hz"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"AcpLabelConfig.{name} must be a positive finite number, got {value}")
        if not np.isfinite(self.f_low_n) or self.f_low_n < 0:
            raise ValueError(f"AcpLabelConfig.f_low_n must be a non-negative finite number, got {self.f_low_n}")
        if self.k_min_n_per_m > self.k_max_n_per_m:
            raise ValueError(
                f"AcpLabelConfig.k_min_n_per_m ({self.k_min_n_per_m}) must not exceed k_max_n_per_m ({self.k_max_n_per_m})"
            )
        if self.f_low_n >= self.f_high_n:
            raise ValueError(f"AcpLabelConfig.f_low_n ({self.f_low_n}) must be below f_high_n ({self.f_high_n})")
        if int(self.smoothing_window_samples) != self.smoothing_window_samples or self.smoothing_window_samples < 1:
            raise ValueError(
                f"AcpLabelConfig.smoothing_window_samples must be a positive integer, got {self.smoothing_window_samples}"
            )

    @property
    def smoothing_window_s(self) -> float:
        """The smoothing window as a duration."""
        return self.smoothing_window_samples / self.sample_rate_hz


@dataclass(frozen=True)
class EpisodeLabels:
    """Per-frame ACP labels of one episode; arrays have the episode's frame count as first axis."""

    reference_pose9: np.ndarray  # (T, 9), the recorded TCP pose in the base frame
    virtual_pose9: np.ndarray  # (T, 9), reference translated by f / k in the tool frame
    stiffness_n_per_m: np.ndarray  # (T,)
    gripper_width_m: np.ndarray  # (T,)
    grasp_force_n: np.ndarray  # (T,)
    force_tcp_n: np.ndarray  # (T, 3), smoothed f = -w_tcp[:3] in the tool frame

    def acp_action(self) -> np.ndarray:
        """The 21-D action rows in ``features.ACP_ACTION_NAMES`` order, float32."""
        return np.concatenate(
            [
                self.reference_pose9,
                self.virtual_pose9,
                self.stiffness_n_per_m[:, None],
                self.gripper_width_m[:, None],
                self.grasp_force_n[:, None],
            ],
            axis=1,
        ).astype(np.float32)

    def position_action(self) -> np.ndarray:
        """The DP baseline's 10-D action (reference pose9 + width), float32."""
        return np.concatenate([self.reference_pose9, self.gripper_width_m[:, None]], axis=1).astype(np.float32)


def centred_moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average along axis 0; near the ends the mean is over the samples that exist."""
    values = np.asarray(values, dtype=float)
    if window < 1:
        raise ValueError(f"moving-average window must be >= 1 sample, got {window}")
    n = values.shape[0]
    if n == 0 or window == 1:
        return values.copy()
    before = (window - 1) // 2
    after = window - 1 - before
    cumulative = np.concatenate([np.zeros((1,) + values.shape[1:]), np.cumsum(values, axis=0)], axis=0)
    index = np.arange(n)
    start = np.clip(index - before, 0, n)
    stop = np.clip(index + after + 1, 0, n)
    count = (stop - start).reshape((n,) + (1,) * (values.ndim - 1))
    return (cumulative[stop] - cumulative[start]) / count


def stiffness_from_force(force_magnitude_n: np.ndarray, config: AcpLabelConfig | None = None) -> np.ndarray:
    """k_max below f_low, k_min above f_high, linear in between (SPEC 5)."""
    config = config or AcpLabelConfig()
    magnitude = np.asarray(force_magnitude_n, dtype=float)
    fraction = np.clip((magnitude - config.f_low_n) / (config.f_high_n - config.f_low_n), 0.0, 1.0)
    return config.k_max_n_per_m - (config.k_max_n_per_m - config.k_min_n_per_m) * fraction


def virtual_target_pose9(
    reference_pose9: np.ndarray, force_tcp_n: np.ndarray, config: AcpLabelConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Virtual target pose9 and stiffness from the reference pose and the tool-frame force ``f`` (batched).

    Below ``f_low`` the virtual target is the reference; otherwise it is the reference translated by
    ``f / k`` along the tool axes: ``world_T_virtual = world_T_reference @ Trans(f / k)``.
    """
    config = config or AcpLabelConfig()
    force = np.asarray(force_tcp_n, dtype=float)
    magnitude = np.linalg.norm(force, axis=-1)
    stiffness = stiffness_from_force(magnitude, config)
    offset_tool_m = np.where((magnitude < config.f_low_n)[..., None], 0.0, force / stiffness[..., None])
    world_T_reference = pose9_to_matrix(reference_pose9)
    reference_T_virtual = make_transform(None, offset_tool_m) if offset_tool_m.ndim == 1 else np.stack(
        [make_transform(None, o) for o in offset_tool_m]
    )
    return matrix_to_pose9(world_T_reference @ reference_T_virtual), stiffness


def label_episode(
    tcp_pose9: np.ndarray,
    gripper_width_m: np.ndarray,
    wrench_left: np.ndarray,
    wrench_right: np.ndarray,
    *,
    frame_times_s: np.ndarray | None = None,
    sample_times_s: np.ndarray | None = None,
    config: AcpLabelConfig | None = None,
) -> EpisodeLabels:
    """Per-frame labels of one episode.

    Args:
        tcp_pose9: (T, 9) recorded TCP poses, one per frame (the reference).
        gripper_width_m: (T,) width stream at the frames.
        wrench_left, wrench_right: (N, 6) external wrenches in the sensor frames. With
            ``sample_times_s`` they are the full-rate stream (N samples at ``config.sample_rate_hz``);
            without, they are one sample per frame (N == T) and the window is scaled to the frame rate.
        frame_times_s: (T,) frame timestamps; required (with per-frame wrenches they give the frame
            rate, which sets the smoothing window in frames).
        sample_times_s: (N,) timestamps of the wrench samples, same clock as ``frame_times_s``.
        config: label constants.
    """
    config = config or AcpLabelConfig()
    poses = np.asarray(tcp_pose9, dtype=float)
    widths = np.asarray(gripper_width_m, dtype=float).reshape(-1)
    left = np.asarray(wrench_left, dtype=float)
    right = np.asarray(wrench_right, dtype=float)
    n_frames = poses.shape[0]
    if poses.shape != (n_frames, 9) or widths.shape != (n_frames,):
        raise ValueError(f"tcp_pose9 must be (T, 9) and gripper_width_m (T,), got {poses.shape} and {widths.shape}")
    if left.shape != right.shape or left.ndim != 2 or left.shape[1] != 6:
        raise ValueError(f"wrench_left / wrench_right must both be (N, 6), got {left.shape} and {right.shape}")
    if not (np.all(np.isfinite(left)) and np.all(np.isfinite(right))):
        raise ValueError("wrench streams contain NaN or inf: drop padded rows (wrench_block NaN padding) before labelling")

    if sample_times_s is None:
        if left.shape[0] != n_frames:
            raise ValueError(f"per-frame wrenches need one sample per frame ({n_frames}), got {left.shape[0]}")
        sample_widths = widths
        if frame_times_s is None:
            raise ValueError(
                "per-frame wrenches need frame_times_s: the smoothing window is a time "
                f"({config.smoothing_window_s:.3f} s), so it is counted in frames at the frame rate"
            )
        span_s = float(frame_times_s[-1] - frame_times_s[0]) if n_frames > 1 else 0.0
        frame_rate_hz = (n_frames - 1) / span_s if span_s > 0 else 1.0
        window = max(1, int(round(config.smoothing_window_s * frame_rate_hz)))
        frame_sample = np.arange(n_frames)
    else:
        if frame_times_s is None:
            raise ValueError("sample_times_s needs frame_times_s to align the wrench stream with the frames")
        frames = np.asarray(frame_times_s, dtype=float)
        samples = np.asarray(sample_times_s, dtype=float)
        if samples.shape != (left.shape[0],) or frames.shape != (n_frames,):
            raise ValueError(f"sample_times_s must be ({left.shape[0]},) and frame_times_s ({n_frames},)")
        if samples.size == 0:
            raise ValueError("the wrench stream is empty: record or convert with the full-rate wrench block")
        order = np.argsort(samples, kind="stable")
        samples, left, right = samples[order], left[order], right[order]
        sample_widths = np.interp(samples, frames, widths)
        window = config.smoothing_window_samples
        # SPEC 3: align by timestamp, nearest earlier sample (the first frame may precede every sample).
        frame_sample = np.clip(np.searchsorted(samples, frames, side="right") - 1, 0, samples.size - 1)

    wrench_tcp = config.geometry.wrench_tcp(left, right, sample_widths)
    force_tcp = -centred_moving_average(wrench_tcp[:, :3], window)[frame_sample]
    grasp = centred_moving_average(config.geometry.grasp_force_n(left, right), window)[frame_sample]
    virtual, stiffness = virtual_target_pose9(poses, force_tcp, config)
    return EpisodeLabels(
        reference_pose9=poses.copy(),
        virtual_pose9=virtual,
        stiffness_n_per_m=stiffness,
        gripper_width_m=widths.copy(),
        grasp_force_n=grasp,
        force_tcp_n=force_tcp,
    )
