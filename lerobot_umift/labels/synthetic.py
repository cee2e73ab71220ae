"""A small synthetic handheld recording in the UMI-FT data contract, for tests, examples and benchmarks.

The gripper descends onto a surface and presses into it with a force that ramps up and back down,
while squeezing with a constant grasp force; the finger wrenches are what the two CoinFTs would
read (external wrench, sensor frames), so labelling it exercises the whole SPEC 5 chain.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lerobot_umift import features as F
from lerobot_umift.control.fingers import FingerGeometry
from lerobot_umift.geometry import invert, make_transform, matrix_to_pose9, rot_x, transform_wrench
from lerobot_umift.recording.alignment import index_at_or_before, wrench_block, wrench_window


def dataset_features(image_size: int = 32, fps: int = 10, use_videos: bool = True, raw_layout: bool = False) -> dict[str, dict]:
    """LeRobot features of an unlabelled UMI-FT recording.

    ``raw_layout``: as ``lerobot-record`` writes it, the wrench block flattened into ``observation.state``
    and no 2-D features; otherwise the features.py contract layout.
    """
    visual = "video" if use_videos else "image"
    rows = F.wrench_block_rows(fps)
    state_names = F.raw_state_names(rows) if raw_layout else F.STATE_NAMES
    features = {
        "observation.state": {"dtype": "float32", "shape": (len(state_names),), "names": list(state_names)},
        F.RGB_KEY: {"dtype": visual, "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]},
        F.DEPTH_KEY: {
            "dtype": visual,
            "shape": (image_size, image_size, 1),
            "names": ["height", "width", "channels"],
            "info": {"is_depth_map": True},
        },
        F.WRENCH_WINDOW_KEY: {"dtype": "float32", "shape": (F.WRENCH_WINDOW_LENGTH, 12), "names": None},
        F.WRENCH_BLOCK_KEY: {"dtype": "float32", "shape": (rows, 13), "names": None},
        "action": {"dtype": "float32", "shape": (F.POSITION_ACTION_DIM,), "names": list(F.HANDHELD_ACTION_NAMES)},
    }
    if raw_layout:
        del features[F.WRENCH_WINDOW_KEY], features[F.WRENCH_BLOCK_KEY]
    return features


def finger_wrenches_for(
    wrench_tcp: np.ndarray, grasp_force_n: float, width_m: float, geometry: FingerGeometry | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Sensor-frame finger wrenches that sum to ``wrench_tcp`` at the TCP and squeeze with ``grasp_force_n``."""
    geometry = geometry or FingerGeometry()
    out = []
    for mount in (geometry.left, geometry.right):
        sensor_T_tcp = invert(mount.tcp_T_sensor(width_m))
        wrench = transform_wrench(sensor_T_tcp, 0.5 * np.asarray(wrench_tcp, dtype=float))
        # Equal and opposite squeeze on the two pads cancels at the TCP.
        wrench[geometry.grasp_axis_index] += geometry.compression_sign * grasp_force_n
        out.append(wrench)
    return out[0], out[1]


def episode_streams(
    n_frames: int, fps: int, seed: int, peak_force_n: float = 12.0, grasp_force_n: float = 5.0
) -> dict[str, np.ndarray]:
    """Per-frame poses/widths and the full-rate wrench stream of one pressing episode, squeezing with
    ``grasp_force_n`` throughout."""
    rng = np.random.default_rng(seed)
    rate = F.WRENCH_SAMPLE_RATE_HZ
    duration = n_frames / fps
    sample_times = np.arange(int(duration * rate)) / rate
    frame_times = np.arange(n_frames) / fps
    # Tool z points down onto the surface (rotation about x by pi): pressing is +z in the tool frame.
    world_R_tcp = rot_x(np.pi)
    height = 0.05 * np.clip(1.0 - 2.0 * frame_times / duration, 0.0, 1.0) + 0.002 * rng.standard_normal()
    poses = np.stack(
        [matrix_to_pose9(make_transform(world_R_tcp, [0.4 + 0.01 * t, 0.0, h])) for t, h in zip(frame_times, height)]
    )
    width = np.full(n_frames, 0.04)
    phase = np.clip((sample_times / duration - 0.5) * 2.0, 0.0, 1.0)
    press = peak_force_n * np.sin(np.pi * phase)  # 0 in free motion, up to peak while pressing
    left = np.empty((sample_times.size, 6))
    right = np.empty((sample_times.size, 6))
    for i, magnitude in enumerate(press):
        # The surface pushes back on the tool: external force along tool -z.
        wrench_tcp = np.array([0.0, 0.0, -magnitude, 0.0, 0.0, 0.0]) + 0.05 * rng.standard_normal(6)
        left[i], right[i] = finger_wrenches_for(wrench_tcp, grasp_force_n, 0.04)
    return {
        "frame_times_s": frame_times,
        "tcp_pose9": poses,
        "gripper_width_m": width,
        "sample_times_s": sample_times,
        "wrench_left": left,
        "wrench_right": right,
    }


def write_dataset(
    root: str | Path,
    repo_id: str = "local/umift_synthetic",
    n_episodes: int = 2,
    n_frames: int = 24,
    fps: int = 10,
    image_size: int = 32,
    use_videos: bool = True,
    with_wrench_block: bool = True,
    raw_layout: bool = False,
    grasp_forces_n: tuple[float, ...] = (5.0,),
):
    """Write an unlabelled UMI-FT recording with ``LeRobotDataset.create`` + ``add_frame``; returns the dataset.

    Episode ``i`` squeezes with ``grasp_forces_n[i % len(grasp_forces_n)]`` newtons.

    Blocks and windows are built with the recorder's own alignment functions, so the contract and raw
    layouts of the same episode hold the same samples.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = dataset_features(image_size, fps, use_videos, raw_layout)
    if not with_wrench_block and not raw_layout:
        features.pop(F.WRENCH_BLOCK_KEY)
    rows = F.wrench_block_rows(fps)
    if not grasp_forces_n or any(not np.isfinite(f) or f < 0 for f in grasp_forces_n):
        raise ValueError(f"grasp_forces_n must be one or more finite forces >= 0 (N), got {grasp_forces_n}")
    dataset = LeRobotDataset.create(repo_id, fps=fps, features=features, root=root, use_videos=use_videos)
    for episode in range(n_episodes):
        grasp = grasp_forces_n[episode % len(grasp_forces_n)]
        streams = episode_streams(n_frames, fps, seed=episode, grasp_force_n=grasp)
        samples = streams["sample_times_s"]
        wrenches = np.concatenate([streams["wrench_left"], streams["wrench_right"]], axis=1)
        for i, t in enumerate(streams["frame_times_s"]):
            block, _ = wrench_block(samples, wrenches, t, t - 1.0 / fps if i else -np.inf, rows)
            window = wrench_window(samples, wrenches, t)
            now = index_at_or_before(samples, t)
            state = np.concatenate(
                [streams["tcp_pose9"][i], [streams["gripper_width_m"][i]], wrenches[now]]
            ).astype(np.float32)
            shade = np.uint8((40 + 8 * i) % 256)  # a frame-dependent grey, wrapping for long episodes
            frame = {
                "observation.state": np.concatenate([state, block.reshape(-1)]) if raw_layout else state,
                F.RGB_KEY: np.full((image_size, image_size, 3), shade, np.uint8),
                F.DEPTH_KEY: np.full((image_size, image_size, 1), 0.2 + 0.01 * i, np.float32),
                "action": state[: F.POSITION_ACTION_DIM].copy(),
                "task": "press",
            }
            if not raw_layout:
                frame[F.WRENCH_WINDOW_KEY] = window
                if with_wrench_block:
                    frame[F.WRENCH_BLOCK_KEY] = block
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return dataset
