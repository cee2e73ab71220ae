"""Assemble one dataset frame from the UMI-FT streams at a frame time (SPEC 3).

RGB, depth, pose and width: the latest sample at or before the frame. Wrenches: the latest pair
for the state vector, every sample of the frame period for the lossless block, and the policy's
strided window. A stream that has gone quiet for longer than its timeout is a device dropout and
raises :class:`StreamDropout`: the recorder ends the episode instead of writing stale frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from lerobot_umift.features import HANDHELD_ACTION_NAMES, STATE_DIM, WRENCH_BLOCK_NAMES, raw_state_names, wrench_block_rows
from lerobot_umift.geometry import make_transform, matrix_to_pose9, rot_x
from lerobot_umift.recording.alignment import index_at_or_before, wrench_block, wrench_window
from lerobot_umift.recording.streams import TimedStream


def resize_rgbd(rgb: np.ndarray, depth: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """RGB (area averaging) and depth (nearest: never invent a depth between two surfaces) at (height, width).

    ``depth`` may be (H, W) or (H, W, 1); it comes back with the same number of axes.
    """
    import cv2

    size = (width, height)
    if rgb.shape[:2] != (height, width):
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    if depth.shape[:2] != (height, width):
        resized = cv2.resize(np.asarray(depth, dtype=np.float32).reshape(depth.shape[:2]), size, interpolation=cv2.INTER_NEAREST)
        depth = resized[..., None] if depth.ndim == 3 else resized
    return rgb, depth


class StreamDropout(RuntimeError):
    """A sensor stream stopped delivering: the episode cannot continue.

    ``stream`` names the stream that went silent (one of :data:`STREAM_NAMES`), where one did.
    """

    def __init__(self, message: str, stream: str | None = None) -> None:
        super().__init__(message)
        self.stream = stream


STREAM_NAMES = ("rgb", "depth", "pose", "width", "wrench")
"""The streams a frame is assembled from."""

PHONE_STREAM_NAMES = ("rgb", "depth", "pose", "width")
"""The streams that come from the phone (the width from its images' finger tags, or its own events)."""

DEFAULT_PHONE_STALE_AFTER_S = 0.5
"""A frame whose newest phone image, depth, pose or width is older than this is a dropout (15 messages at 30 Hz)."""

DEFAULT_WRENCH_STALE_AFTER_S = 0.1
"""A frame whose newest finger wrench is older than this is a dropout (36 samples at 360 Hz)."""


def public_camera_T_tcp() -> np.ndarray:
    """Phone camera to TCP of the public iPhone 15 Pro mount (SPEC 3): Rx(15 deg) then diag(1, -1, -1),
    translation (0, -0.065, -0.212) m. Unverified against the mount drawing: configuration, not truth."""
    return make_transform(rot_x(np.deg2rad(15.0)) @ np.diag([1.0, -1.0, -1.0]), [0.0, -0.065, -0.212])


@dataclass(frozen=True)
class AssemblerConfig:
    """How frames are built.

    Args:
        fps: dataset frame rate.
        wrench_rate_hz: nominal CoinFT rate (sizes the lossless block).
        camera_T_tcp: the TCP in the phone-camera frame (4x4).
        stale_after_s: a stream whose newest sample is older than this at a frame is a dropout;
            per stream: rgb, depth, pose, width, wrench.
    """

    fps: float = 10.0
    wrench_rate_hz: float = 360.0
    camera_T_tcp: tuple[tuple[float, ...], ...] = tuple(map(tuple, public_camera_T_tcp()))
    stale_after_s: tuple[tuple[str, float], ...] = (
        *((name, DEFAULT_PHONE_STALE_AFTER_S) for name in PHONE_STREAM_NAMES),
        ("wrench", DEFAULT_WRENCH_STALE_AFTER_S),
    )

    def with_stale_after(self, names: str | tuple[str, ...], seconds: float) -> AssemblerConfig:
        """This config with the dropout limit of one stream, or of each of several, replaced."""
        names = (names,) if isinstance(names, str) else tuple(names)
        unknown = [name for name in names if name not in STREAM_NAMES]
        if unknown:
            raise ValueError(f"unknown stream {unknown[0]!r}: choose one of {STREAM_NAMES}")
        return replace(self, stale_after_s=tuple((n, seconds if n in names else s) for n, s in self.stale_after_s))

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"AssemblerConfig.fps must be positive, got {self.fps}")
        if not (math.isfinite(self.wrench_rate_hz) and self.wrench_rate_hz > 0):
            raise ValueError(f"AssemblerConfig.wrench_rate_hz must be positive, got {self.wrench_rate_hz}")
        if np.asarray(self.camera_T_tcp).shape != (4, 4):
            raise ValueError("AssemblerConfig.camera_T_tcp must be a 4x4 transform")
        limits = dict(self.stale_after_s)
        if set(limits) != set(STREAM_NAMES):
            raise ValueError(f"AssemblerConfig.stale_after_s must give one limit per stream {STREAM_NAMES}, got {sorted(limits)}")
        bad = {name: limit for name, limit in limits.items() if not (math.isfinite(limit) and limit > 0)}
        if bad:
            raise ValueError(f"AssemblerConfig.stale_after_s must be positive seconds, got {bad}")

    @property
    def block_rows(self) -> int:
        """Rows of the per-frame wrench block."""
        return wrench_block_rows(self.fps, self.wrench_rate_hz)


@dataclass
class HandheldFrame:
    """One assembled frame."""

    time_s: float
    rgb: np.ndarray
    depth_m: np.ndarray
    state: np.ndarray
    wrench_window: np.ndarray
    wrench_block: np.ndarray
    block_overflow: int
    skipped_samples: int = 0  # samples before the block's start that the previous frame did not hold (a pause)
    since_previous_s: float = math.nan  # time since the previous frame (NaN for the first)


def observation_of(frame: HandheldFrame, fps: int) -> dict:
    """A :class:`HandheldFrame` as the ``umi_ft_handheld`` robot's observation dict (the same keys ``get_observation`` returns)."""
    names = raw_state_names(wrench_block_rows(fps))
    observation: dict = {"rgb": frame.rgb, "depth": frame.depth_m}
    observation.update(zip(names, np.concatenate([frame.state, frame.wrench_block.reshape(-1)]).tolist()))
    return observation


def action_of(frame: HandheldFrame) -> dict:
    """The handheld action of a frame: its own TCP pose9 and gripper width (what the teleoperator returns)."""
    return dict(zip(HANDHELD_ACTION_NAMES, frame.state[: len(HANDHELD_ACTION_NAMES)].tolist()))


class FrameAssembler:
    """Holds one :class:`TimedStream` per sensor and builds frames from them."""

    def __init__(self, config: AssemblerConfig | None = None) -> None:
        self.config = config or AssemblerConfig()
        self.streams = {name: TimedStream(name) for name in STREAM_NAMES}
        self._camera_T_tcp = np.asarray(self.config.camera_T_tcp, dtype=float)
        self._previous_frame_time_s: float | None = None
        self._last_block_sample_s: float | None = None
        self.frames = 0
        self.wrench_samples_in_blocks = 0
        self.block_overflow = 0
        self.skipped_samples = 0

    def start_episode(self, first_frame_time_s: float | None = None) -> None:
        """Forget the previous frame so the next block starts one frame period before the first frame."""
        self._previous_frame_time_s = None
        self._last_block_sample_s = None
        self.wrench_samples_in_blocks = 0
        self.block_overflow = 0
        self.skipped_samples = 0

    def _latest(self, name: str, time_s: float):
        sample = self.streams[name].latest_at_or_before(time_s)
        stale_after = dict(self.config.stale_after_s)[name]
        if sample is None:
            raise StreamDropout(f"no {name} sample at or before t={time_s:.3f} s: is the {name} stream connected?", stream=name)
        last = self.streams[name].last_time_s
        if time_s - last > stale_after:
            raise StreamDropout(
                f"the {name} stream has been silent for {time_s - last:.2f} s (limit {stale_after:g} s): device dropped out",
                stream=name,
            )
        return sample

    def _block_start_s(self, time_s: float) -> float:
        """Samples after this time go into the frame's block.

        Within an episode a block starts right after the last sample the previous block held, so a
        sample that reached the buffer late is carried by the next frame instead of being lost. A
        pause of more than three frame periods (between episodes) starts afresh one period back.
        """
        period = 1.0 / self.config.fps
        previous = self._previous_frame_time_s
        if previous is None or time_s - previous > 3 * period or self._last_block_sample_s is None:
            return time_s - period
        return self._last_block_sample_s

    def assemble(self, time_s: float) -> HandheldFrame:
        """The frame at ``time_s`` (laptop clock)."""
        _, rgb = self._latest("rgb", time_s)
        _, depth = self._latest("depth", time_s)
        _, world_T_camera = self._latest("pose", time_s)
        _, width = self._latest("width", time_s)
        self._latest("wrench", time_s)
        times, wrenches = self.streams["wrench"].arrays()
        block_start_s = self._block_start_s(time_s)
        skipped = 0
        if self._last_block_sample_s is not None and block_start_s > self._last_block_sample_s:
            # A pause restarted the block: the samples between the previous block and this one are in no frame.
            skipped = int(np.searchsorted(times, block_start_s, side="right") - np.searchsorted(times, self._last_block_sample_s, side="right"))
        since_previous_s = math.nan if self._previous_frame_time_s is None else time_s - self._previous_frame_time_s
        block, overflow = wrench_block(times, wrenches, time_s, block_start_s, self.config.block_rows)
        window = wrench_window(times, wrenches, time_s)
        latest = window[-1]
        state = np.empty(STATE_DIM, dtype=np.float32)
        state[:9] = matrix_to_pose9(np.asarray(world_T_camera, dtype=float) @ self._camera_T_tcp)
        state[9] = float(np.asarray(width).reshape(-1)[0])
        state[10:22] = latest
        self._previous_frame_time_s = time_s
        if not np.isnan(block[0, 0]):
            # Exact float64 time of the newest sample the block holds (the block itself is float32).
            self._last_block_sample_s = float(times[index_at_or_before(times, time_s)])
        self.frames += 1
        self.wrench_samples_in_blocks += int(np.sum(~np.isnan(block[:, 0])))
        self.block_overflow += overflow
        self.skipped_samples += skipped
        depth = np.asarray(depth, dtype=np.float32)
        if depth.ndim == 2:
            depth = depth[..., None]
        return HandheldFrame(
            time_s, np.asarray(rgb, dtype=np.uint8), depth, state, window, block, overflow, skipped, since_previous_s
        )


BLOCK_COLUMNS = len(WRENCH_BLOCK_NAMES)
