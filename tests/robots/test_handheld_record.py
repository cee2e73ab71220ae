"""The handheld UMI-FT through LeRobot's own `lerobot-record`, replaying a raw session (no hardware)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_umift.features import STATE_DIM, block_rows_from_names, split_raw_state
from lerobot_umift.recording.session import write_session
from lerobot_umift.recording.synthetic import synthetic_session

LEROBOT_RECORD = Path(sys.executable).with_name("lerobot-record")


def sample_indices(blocks: np.ndarray) -> np.ndarray:
    """The synthetic session encodes each sample's index: right.fx = 0.5 * left.tz + 0.01 * index."""
    valid = ~np.isnan(blocks[..., 0])
    values = blocks[..., 1:][valid]
    return np.round((values[:, 6] - 0.5 * values[:, 5]) / 0.01).astype(int)


def record(
    tmp_path: Path, session_dir: Path, episodes: int, extra_env: dict | None = None, reset_time_s: float = 0.5
) -> subprocess.CompletedProcess:
    device = [f"--{side}.session={session_dir}" for side in ("robot", "teleop")]
    device += [f"--{side}.{k}={v}" for side in ("robot", "teleop") for k, v in (("image_height", 48), ("image_width", 64))]
    command = [
        str(LEROBOT_RECORD),
        "--robot.type=umi_ft_handheld",
        "--teleop.type=umi_ft_handheld",
        *device,
        "--dataset.repo_id=local/umift_handheld",
        f"--dataset.root={tmp_path / 'dataset'}",
        "--dataset.single_task=wipe the whiteboard",
        f"--dataset.num_episodes={episodes}",
        "--dataset.episode_time_s=1",
        f"--dataset.reset_time_s={reset_time_s}",
        "--dataset.fps=10",
        "--dataset.push_to_hub=false",
        "--play_sounds=false",
    ]
    env = {**os.environ, **(extra_env or {})}
    return subprocess.run(command, capture_output=True, text=True, timeout=240, env=env)


@pytest.fixture()
def session_dir(tmp_path):
    return write_session(tmp_path / "session", synthetic_session(duration_s=8.0))


def test_lerobot_record_writes_a_dataset_with_every_force_sample(tmp_path, session_dir, hf_home):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    result = record(tmp_path, session_dir, episodes=2)
    assert result.returncode == 0, result.stderr[-3000:]

    dataset = LeRobotDataset("local/umift_handheld", root=tmp_path / "dataset")
    assert dataset.num_episodes == 2
    assert dataset.fps == 10
    names = dataset.features["observation.state"]["names"]
    rows = block_rows_from_names(names)
    assert rows == 72 and names[:STATE_DIM][9] == "gripper.width_m"
    depth_info = dataset.meta.info.features["observation.images.depth"]["info"]
    assert depth_info["is_depth_map"] and depth_info["depth_unit"] == "m"

    item = dataset[0]
    assert tuple(item["observation.images.rgb"].shape) == (3, 48, 64)
    assert tuple(item["observation.images.depth"].shape) == (1, 48, 64)
    depth_mm = item["observation.images.depth"].numpy()
    assert 250 < depth_mm.min() and depth_mm.max() < 600  # the session's 0.3..0.55 m, read back in mm
    assert tuple(item["action"].shape) == (10,)

    frames = [dataset[i] for i in range(dataset.num_frames)]
    episode = np.array([int(f["episode_index"]) for f in frames])
    timestamps = np.array([float(f["timestamp"]) for f in frames])
    states = np.stack([f["observation.state"].numpy() for f in frames])
    actions = np.stack([f["action"].numpy() for f in frames])
    for e in range(2):
        in_episode = episode == e
        # 1 s at 10 fps; on a loaded machine lerobot-record's loop overruns and takes fewer frames.
        assert 5 <= in_episode.sum() <= 10
        assert np.allclose(np.diff(timestamps[in_episode]), 0.1, atol=1e-4)
        state, blocks = split_raw_state(states[in_episode], rows)
        # The teleop action is the device's own pose and width at the same frame.
        assert np.allclose(actions[in_episode], state[:, :10], atol=1e-6)
        # Lossless force: consecutive samples with no gap and no duplicate, about 36 per frame at 360 Hz / 10 fps.
        indices = sample_indices(blocks)
        assert np.all(np.diff(indices) == 1), "a force sample was lost or duplicated"
        assert 36 * (in_episode.sum() - 1) <= len(indices) <= 72 * in_episode.sum()
        # The state's wrench is the newest sample of the frame's block.
        last_rows = [block[~np.isnan(block[:, 0])][-1, 1:] for block in blocks]
        assert np.allclose(state[:, 10:22], np.stack(last_rows), atol=1e-5)


def test_a_device_dropout_keeps_the_saved_episodes(tmp_path, hf_home):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    session = synthetic_session(duration_s=30.0)
    cut = session.wrench_times_s < session.wrench_times_s[0] + 2.2  # the CoinFT link dies after 2.2 s
    session.wrench_times_s, session.wrench_left, session.wrench_right = (
        session.wrench_times_s[cut],
        session.wrench_left[cut],
        session.wrench_right[cut],
    )
    session_dir = write_session(tmp_path / "session", session)
    result = record(tmp_path, session_dir, episodes=3)
    assert result.returncode != 0
    assert "wrench stream has been silent" in result.stderr
    dataset = LeRobotDataset("local/umift_handheld", root=tmp_path / "dataset")
    assert dataset.num_episodes == 1
    # The first episode, whole: 1 s at 10 fps (fewer frames when the loop overruns on a loaded machine), every one readable.
    states = np.stack([dataset[i]["observation.state"].numpy() for i in range(dataset.num_frames)])
    assert 5 <= len(states) <= 10 and np.all(np.isfinite(states[:, :STATE_DIM]))


def test_a_dropout_in_the_reset_phase_keeps_the_episode_just_recorded(tmp_path, hf_home):
    """LeRobot saves an episode only after its reset phase; a dropout there must not lose it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    session = synthetic_session(duration_s=30.0)
    cut = session.wrench_times_s < session.wrench_times_s[0] + 1.6  # episode 0: 0.1 .. 1.1 s, reset: 1.1 .. 3.1 s
    session.wrench_times_s, session.wrench_left, session.wrench_right = (
        session.wrench_times_s[cut],
        session.wrench_left[cut],
        session.wrench_right[cut],
    )
    session_dir = write_session(tmp_path / "session", session)
    result = record(tmp_path, session_dir, episodes=3, reset_time_s=2)
    assert result.returncode != 0  # the next episode stops on the dropout
    assert "dropped out during lerobot-record's reset phase: the episode just recorded is still saved" in result.stderr
    dataset = LeRobotDataset("local/umift_handheld", root=tmp_path / "dataset")
    assert dataset.num_episodes == 1
    states = np.stack([dataset[i]["observation.state"].numpy() for i in range(dataset.num_frames)])
    assert 5 <= len(states) <= 10 and np.all(np.isfinite(states[:, :STATE_DIM]))


def test_plugin_discovery_builds_both_devices(session_dir):
    from lerobot.robots.utils import make_robot_from_config
    from lerobot.teleoperators.utils import make_teleoperator_from_config
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    from lerobot.robots.config import RobotConfig
    from lerobot.teleoperators.config import TeleoperatorConfig

    robot_config = RobotConfig.get_choice_class("umi_ft_handheld")(session=str(session_dir))
    teleop_config = TeleoperatorConfig.get_choice_class("umi_ft_handheld")(session=str(session_dir))
    robot = make_robot_from_config(robot_config)
    teleop = make_teleoperator_from_config(teleop_config)
    assert robot.name == "umi_ft_handheld" and teleop.name == "umi_ft_handheld"
    assert set(teleop.action_features) == set(robot.action_features)
    assert robot.observation_features["depth"] == (240, 320, 1)
    robot.connect()
    teleop.connect()
    try:
        observation = robot.get_observation()
        action = teleop.get_action()
        assert observation["rgb"].shape == (240, 320, 3)
        assert action["tcp.x"] == pytest.approx(observation["tcp.x"])
    finally:
        teleop.disconnect()
        robot.disconnect()


def test_bad_source_settings_name_the_fix():
    from lerobot_robot_umift import UmiFtHandheldConfig

    with pytest.raises(ValueError, match="session=<folder"):
        UmiFtHandheldConfig(source="replay")
    with pytest.raises(ValueError, match="source must be one of"):
        UmiFtHandheldConfig(source="bluetooth", session="x")
    with pytest.raises(ValueError, match="coinft_frame_timeout_s must be positive"):
        UmiFtHandheldConfig(source="live", coinft_port="/dev/ttyACM0", coinft_frame_timeout_s=0)
    with pytest.raises(ValueError, match="wrench_stale_after_s must be positive"):
        UmiFtHandheldConfig(source="live", coinft_port="/dev/ttyACM0", wrench_stale_after_s=-1.0)
