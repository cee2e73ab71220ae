"""umift convert: raw sessions and a public zarr replay buffer -> LeRobotDataset, reloaded with LeRobot's loader."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_umift.cli import main as umift
from lerobot_umift.data.converter import ConvertConfig, convert
from lerobot_umift.data.zarr_source import write_replay_buffer
from lerobot_umift.features import block_rows_from_names, split_raw_state
from lerobot_umift.geometry import matrix_to_pose9, pose9_to_matrix
from lerobot_umift.recording.assembler import public_camera_T_tcp
from lerobot_umift.recording.session import read_session, write_session
from lerobot_umift.recording.synthetic import synthetic_session
from lerobot_umift.sensors.aruco import CameraIntrinsics, render_tag_scene

from .conftest import episode_states, load_dataset, sample_indices

H, W = 48, 64
LEROBOT_RECORD = Path(sys.executable).with_name("lerobot-record")


def small_config(root: Path, **overrides) -> ConvertConfig:
    return ConvertConfig(repo_id="local/converted", root=str(root), image_height=H, image_width=W, **overrides)


@pytest.fixture()
def sessions_dir(tmp_path):
    folder = tmp_path / "sessions"
    for i, offset in enumerate((0.0, 0.25)):
        write_session(folder / f"session_{i}", synthetic_session(duration_s=1.5, seed=i, start_s=1000.0 + 100 * i, phone_clock_offset_s=offset))
    return folder


def test_a_folder_of_sessions_becomes_one_episode_each_with_every_force_sample(tmp_path, sessions_dir, hf_home):
    summary = convert([sessions_dir], small_config(tmp_path / "ds"), progress=False)
    assert [e.kept for e in summary.episodes] == [True, True]
    assert sum(e.dropped_force_samples for e in summary.episodes) == 0
    assert "phone clock offset (s): +0.0000, +0.2500" in summary.lines()

    dataset = load_dataset("local/converted", tmp_path / "ds")
    assert dataset.num_episodes == 2 and dataset.fps == 10
    episodes, timestamps, states = episode_states(dataset)
    rows = block_rows_from_names(dataset.features["observation.state"]["names"])
    for e in range(2):
        mask = episodes == e
        assert np.allclose(np.diff(timestamps[mask]), 0.1, atol=1e-4)
        state, blocks = split_raw_state(states[mask], rows)
        indices = sample_indices(blocks)
        assert np.all(np.diff(indices) == 1), "a force sample was lost or duplicated"
        assert len(indices) == summary.episodes[e].force_samples == mask.sum() * 36
        # The pose is the session's ARKit pose at the frame mapped through the phone mount.
        session = read_session(sessions_dir / f"session_{e}")
        first_frame_s = max(session.rgb_times_s[0], session.depth_times_s[0], session.pose_times_s[0], session.width_times_s[0], session.wrench_times_s[0]) + 0.1
        pose_index = np.searchsorted(session.pose_times_s, first_frame_s, side="right") - 1
        expected = matrix_to_pose9(session.world_T_camera[pose_index] @ public_camera_T_tcp())
        assert np.allclose(state[0, :9], expected, atol=1e-5)
    item = dataset[0]
    assert tuple(item["observation.images.depth"].shape) == (1, H, W)
    assert 250 < item["observation.images.depth"].min() and item["observation.images.depth"].max() < 600  # mm
    card = (tmp_path / "ds" / "README.md").read_text()
    assert "wrench_block.RR" in card and "sensor frame" in card and "Episodes: 2" in card
    assert "converted with `umift convert`" in card


def test_features_equal_a_lerobot_record_recording_of_the_same_session(tmp_path, hf_home):
    session_dir = write_session(tmp_path / "session", synthetic_session(duration_s=4.0))
    sides = ("robot", "teleop")
    command = [
        str(LEROBOT_RECORD),
        "--robot.type=umi_ft_handheld",
        "--teleop.type=umi_ft_handheld",
        *[f"--{side}.session={session_dir}" for side in sides],
        *[f"--{side}.{key}={value}" for side in sides for key, value in (("image_height", H), ("image_width", W))],
        "--dataset.repo_id=local/recorded",
        f"--dataset.root={tmp_path / 'recorded'}",
        "--dataset.single_task=wipe",
        "--dataset.num_episodes=1",
        "--dataset.episode_time_s=1",
        "--dataset.reset_time_s=0",
        "--dataset.fps=10",
        "--dataset.push_to_hub=false",
        "--play_sounds=false",
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=240, env=dict(os.environ))
    assert result.returncode == 0, result.stderr[-3000:]
    convert([session_dir], small_config(tmp_path / "converted"), progress=False)
    recorded = load_dataset("local/recorded", tmp_path / "recorded")
    converted = load_dataset("local/converted", tmp_path / "converted")
    assert converted.meta.features == recorded.meta.features
    assert converted.meta.robot_type == recorded.meta.robot_type == "umi_ft_handheld"
    # And the frames decode to the same kinds of values.
    for key in ("observation.images.rgb", "observation.images.depth", "observation.state", "action"):
        assert converted[0][key].shape == recorded[0][key].shape and converted[0][key].dtype == recorded[0][key].dtype


def test_the_public_zarr_replay_buffer_converts(tmp_path, hf_home):
    sessions = [synthetic_session(duration_s=1.5, seed=s, start_s=2000.0 + 50 * s) for s in range(2)]
    world_T_tcp = [s.world_T_camera for s in sessions]
    buffer = write_replay_buffer(tmp_path / "replay_buffer.zarr", sessions, world_T_tcp)
    assert umift(["convert", str(buffer), "--repo-id", "local/zarr", "--root", str(tmp_path / "ds"), "--image-height", str(H),
                  "--image-width", str(W), "--no-progress"]) == 0
    dataset = load_dataset("local/zarr", tmp_path / "ds")
    assert dataset.num_episodes == 2
    episodes, _, states = episode_states(dataset)
    rows = block_rows_from_names(dataset.features["observation.state"]["names"])
    for e in range(2):
        state, blocks = split_raw_state(states[episodes == e], rows)
        assert np.all(np.diff(sample_indices(blocks)) == 1)
        # ts_pose_fb_0 is used as the TCP pose as it is.
        assert np.all(np.isfinite(state))
        pose_x = sessions[e].world_T_camera[:, 0, 3]
        assert pose_x.min() - 1e-6 <= state[:, 0].min() and state[:, 0].max() <= pose_x.max() + 1e-6
        width = sessions[e].width_m
        assert width.min() - 1e-6 <= state[:, 9].min() and state[:, 9].max() <= width.max() + 1e-6

    # The same buffer read as camera poses: every frame's pose is the TCP one times the phone mount's camera_T_tcp.
    assert umift(["convert", str(buffer), "--repo-id", "local/zarr_cam", "--root", str(tmp_path / "ds_cam"), "--image-height",
                  str(H), "--image-width", str(W), "--zarr-poses", "camera", "--no-progress"]) == 0
    _, _, camera_states = episode_states(load_dataset("local/zarr_cam", tmp_path / "ds_cam"))
    as_tcp, as_camera = pose9_to_matrix(states[:, :9]), pose9_to_matrix(camera_states[:, :9])
    np.testing.assert_allclose(as_camera, as_tcp @ public_camera_T_tcp(), atol=1e-5)
    assert np.abs(as_camera[:, :3, 3] - as_tcp[:, :3, 3]).max() > 0.1  # the mount's 22 cm, not a rounding


def test_a_zarr_with_unsynchronised_finger_clocks_and_no_depth(tmp_path, hf_home):
    import zarr

    session = synthetic_session(duration_s=1.2)
    buffer = write_replay_buffer(tmp_path / "rb.zarr", [session])
    group = zarr.open_group(str(buffer), mode="a")["data"]["episode_0"]
    del group["depth_0"]
    assert umift(["convert", str(buffer), "--repo-id", "local/z", "--root", str(tmp_path / "ds1"), "--no-progress"]) == 2
    shifted = group["wrench_time_stamps_right_0"][:] + 0.0005
    group["wrench_time_stamps_right_0"][:] = shifted
    summary = convert([buffer], small_config(tmp_path / "ds2", fill_missing_depth=True), progress=False)
    assert summary.saved and summary.saved[0].frames >= 10 and summary.saved[0].dropped_force_samples == 0
    dataset = load_dataset("local/converted", tmp_path / "ds2")
    assert float(dataset[0]["observation.images.depth"].max()) < 20  # an all-zero map (no return), in mm


def test_the_right_finger_is_paired_by_nearest_earlier_sample_never_a_later_one(caplog):
    from lerobot_umift.data.zarr_source import ZarrSourceError, resample_right_finger

    left_times = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    right_times = np.array([1.5, 2.0, 2.5, 3.9])
    left = np.arange(5.0)[:, None] * np.ones(6)
    right = 10 + np.arange(4.0)[:, None] * np.ones(6)
    times, kept_left, paired = resample_right_finger(left_times, left, right_times, right)
    np.testing.assert_array_equal(times, [2.0, 3.0, 4.0])  # 0 s and 1 s come before the right's first sample
    np.testing.assert_array_equal(kept_left[:, 0], [2.0, 3.0, 4.0])
    np.testing.assert_array_equal(paired[:, 0], [11.0, 12.0, 13.0])  # 2.0 -> 2.0, 3.0 -> 2.5, 4.0 -> 3.9
    assert "2 left-finger samples before the right finger's first one" in caplog.text
    with pytest.raises(ZarrSourceError, match="on one clock"):
        resample_right_finger(left_times, left, right_times + 10, right)


def test_zarr_stamps_in_milliseconds_are_named(tmp_path, hf_home, capsys):
    import zarr

    buffer = write_replay_buffer(tmp_path / "rb.zarr", [synthetic_session(duration_s=1.0)])
    group = zarr.open_group(str(buffer), mode="a")["data"]["episode_0"]
    group["rgb_time_stamps_0"][:] = group["rgb_time_stamps_0"][:] * 1000.0
    assert umift(["convert", str(buffer), "--repo-id", "local/z", "--root", str(tmp_path / "ds"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "rgb_time_stamps_0: samples" in err and "divide milliseconds by 1000" in err


def test_a_session_without_width_gets_it_from_the_aruco_tags(tmp_path, hf_home):
    session = synthetic_session(duration_s=1.6, image_size=(240, 320))
    intrinsics = CameraIntrinsics.from_fov(320, 240)
    # A calibration-style clip: held closed, opened fully, held open, closed again.
    elapsed = session.rgb_times_s - session.rgb_times_s[0]
    true_width = np.interp(elapsed, [0.0, 0.3, 0.7, 1.0, 1.4, 1.6], [0.0, 0.0, 0.11, 0.11, 0.0, 0.0])
    session.rgb = np.stack([
        render_tag_scene(intrinsics, (240, 320), {0: np.array([-w / 2 - 0.012, 0.03, 0.12]), 1: np.array([w / 2 + 0.012, 0.03, 0.12])})
        for w in true_width
    ])
    session.width_times_s, session.width_m = np.zeros(0), np.zeros(0)
    session_dir = write_session(tmp_path / "session", session)
    summary = convert([session_dir], small_config(tmp_path / "ds"), progress=False)
    assert "width from ArUco tags" in summary.saved[0].note
    dataset = load_dataset("local/converted", tmp_path / "ds")
    _, _, states = episode_states(dataset)
    widths = states[:, 9]
    frame_s = max(session.rgb_times_s[0], session.depth_times_s[0], session.pose_times_s[0], session.wrench_times_s[0]) + 0.1 + 0.1 * np.arange(len(widths))
    # The frame takes the latest RGB (hence width) sample at or before its time.
    expected = true_width[np.searchsorted(session.rgb_times_s, frame_s, side="right") - 1]
    assert np.max(np.abs(widths - expected)) < 2e-3  # through the session's lossy mp4


def test_a_dropout_discards_the_episode_unless_keep_partial(tmp_path, hf_home):
    session = synthetic_session(duration_s=3.0)
    start = session.wrench_times_s[0]
    cut = (session.wrench_times_s < start + 1.0) | (session.wrench_times_s > start + 1.6)  # the CoinFT link drops for 0.6 s
    session.wrench_times_s, session.wrench_left, session.wrench_right = session.wrench_times_s[cut], session.wrench_left[cut], session.wrench_right[cut]
    # A second, intact session after it must still be converted.
    write_session(tmp_path / "src" / "a_broken", session)
    write_session(tmp_path / "src" / "b_intact", synthetic_session(duration_s=1.0, seed=3))
    discarded = convert([tmp_path / "src"], small_config(tmp_path / "ds1"), progress=False)
    assert [e.kept for e in discarded.episodes] == [False, True]
    assert "--keep-partial" in discarded.episodes[0].note
    assert load_dataset("local/converted", tmp_path / "ds1").num_episodes == 1
    kept = convert([tmp_path / "src"], small_config(tmp_path / "ds2", keep_partial=True), progress=False)
    assert [e.kept for e in kept.episodes] == [True, True]
    assert 5 <= kept.episodes[0].frames <= 10 and "partial episode kept" in kept.episodes[0].note
    dataset = load_dataset("local/converted", tmp_path / "ds2")
    assert dataset.num_episodes == 2 and dataset.num_frames == kept.episodes[0].frames + kept.episodes[1].frames


def test_a_session_missing_a_stream_is_one_clear_line(tmp_path, sessions_dir, capsys, hf_home):
    os.remove(sessions_dir / "session_1" / "coinft_right.csv")
    code = umift(["convert", str(sessions_dir / "session_1"), "--repo-id", "local/x", "--root", str(tmp_path / "ds"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "coinft_right.csv" in err[0] and "right CoinFT samples" in err[0]
    assert not (tmp_path / "ds").exists()
    assert umift(["convert", str(tmp_path / "nowhere"), "--repo-id", "local/x", "--root", str(tmp_path / "ds2")]) == 2
    assert "does not exist" in capsys.readouterr().err
    shutil.rmtree(sessions_dir / "session_0" / "phone")
    assert umift(["convert", str(sessions_dir / "session_0"), "--repo-id", "local/x", "--root", str(tmp_path / "ds3")]) == 2
    assert "poses.json" in capsys.readouterr().err


def test_a_flat_replay_buffer_with_episode_ends_converts(tmp_path, hf_home):
    import zarr

    sessions = [synthetic_session(duration_s=1.2, seed=s, start_s=3000.0 + 10 * s) for s in range(2)]
    grouped = zarr.open_group(str(write_replay_buffer(tmp_path / "grouped.zarr", sessions)), mode="r")["data"]
    flat = zarr.open_group(str(tmp_path / "flat.zarr"), mode="w")
    data, meta = flat.create_group("data"), flat.create_group("meta")
    streams = {"rgb": ("rgb_0", "rgb_time_stamps_0"), "robot": ("ts_pose_fb_0", "robot_time_stamps_0"),
               "gripper": ("gripper_0", "gripper_time_stamps_0"), "depth": ("depth_0", "depth_time_stamps_0"),
               "wrench": ("wrench_left_0", "wrench_right_0", "wrench_time_stamps_left_0", "wrench_time_stamps_right_0")}
    for stream, names in streams.items():
        for name in names:
            data.create_dataset(name, data=np.concatenate([grouped[f"episode_{i}"][name][:] for i in range(2)]))
        meta.create_dataset(f"episode_{stream}0_len", data=np.cumsum([len(grouped[f"episode_{i}"][names[0]]) for i in range(2)]))
    summary = convert([tmp_path / "flat.zarr"], small_config(tmp_path / "ds"), progress=False)
    assert len(summary.saved) == 2 and all(e.dropped_force_samples == 0 for e in summary.saved)
    dataset = load_dataset("local/converted", tmp_path / "ds")
    episodes, _, states = episode_states(dataset)
    rows = block_rows_from_names(dataset.features["observation.state"]["names"])
    for e in range(2):
        _, blocks = split_raw_state(states[episodes == e], rows)
        assert np.all(np.diff(sample_indices(blocks)) == 1)


def test_a_zarr_missing_an_array_is_one_clear_line(tmp_path, capsys, hf_home):
    import zarr

    buffer = write_replay_buffer(tmp_path / "rb.zarr", [synthetic_session(duration_s=1.0)])
    del zarr.open_group(str(buffer), mode="a")["data"]["episode_0"]["wrench_right_0"]
    assert umift(["convert", str(buffer), "--repo-id", "local/z", "--root", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "episode_0 has no wrench_right_0" in err[0] and "re-export" in err[0]
    assert not (tmp_path / "ds").exists()


def test_width_calibration_from_a_clip_or_a_file(tmp_path):
    import cv2

    from lerobot_umift.data.converter import ConversionError, width_calibration_for

    intrinsics = CameraIntrinsics.from_fov(320, 240)
    clip = tmp_path / "open_close.mp4"
    video = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"mp4v"), 30, (320, 240))
    for width in np.concatenate([np.zeros(5), np.linspace(0, 0.11, 10), np.full(5, 0.11), np.linspace(0.11, 0, 10), np.zeros(5)]):
        half = width / 2 + 0.012
        frame = render_tag_scene(intrinsics, (240, 320), {0: np.array([-half, 0.03, 0.12]), 1: np.array([half, 0.03, 0.12])})
        video.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    video.release()
    calibration, source = width_calibration_for(None, small_config(tmp_path / "a", width_clip=str(clip)))
    assert "clip" in source
    assert calibration.open_distance_px - calibration.closed_distance_px == pytest.approx(intrinsics.fx * 0.11 / 0.12, abs=1.0)
    saved = calibration.save(tmp_path / "width.json")
    loaded, source = width_calibration_for(None, small_config(tmp_path / "b", width_calibration=str(saved)))
    assert loaded == calibration and "width.json" in source
    with pytest.raises(ConversionError, match="not a video file"):
        width_calibration_for(None, small_config(tmp_path / "c", width_clip=str(tmp_path / "missing.mp4")))


def test_a_bad_session_names_itself_and_the_card_counts_only_saved_episodes(tmp_path, hf_home):
    import re

    from lerobot_umift.data.converter import ConversionError

    sessions = tmp_path / "sessions"
    write_session(sessions / "s0", synthetic_session(duration_s=1.5))
    bad = synthetic_session(duration_s=1.5)
    bad.width_times_s, bad.width_m = np.zeros(0), np.zeros(0)  # no width file, and no ArUco tags to read one from
    write_session(sessions / "s1", bad)
    write_session(sessions / "s2", synthetic_session(duration_s=1.5, seed=2))
    with pytest.raises(ConversionError, match=r"^s1: the session has no gripper_width.csv"):
        convert([sessions], small_config(tmp_path / "ds"), progress=False)
    dataset = load_dataset("local/converted", tmp_path / "ds")
    card = (tmp_path / "ds" / "README.md").read_text()
    assert dataset.num_episodes == 1
    assert re.search(r"- Episodes: (\d+);", card).group(1) == "1"


def test_a_session_without_calibrated_wrenches_is_refused_by_convert(tmp_path, hf_home):
    from lerobot_umift.data.converter import ConversionError

    session = synthetic_session(duration_s=1.0)
    session.wrench_left[:], session.wrench_right[:] = np.nan, np.nan
    write_session(tmp_path / "sessions" / "s0", session)
    with pytest.raises(ConversionError, match=r"s0: .*without a CoinFT calibration.*umift coinft record --left-calibration"):
        convert([tmp_path / "sessions" / "s0"], small_config(tmp_path / "ds"), progress=False)


def test_the_hub_card_carries_our_card_body(tmp_path, hf_home):
    """LeRobot's push_to_hub pushes its own card over README.md; its dataset_description must hold ours."""
    from lerobot.datasets.utils import create_lerobot_dataset_card

    from lerobot_umift.data.dataset_card import hub_card_kwargs

    write_session(tmp_path / "sessions" / "s0", synthetic_session(duration_s=1.0))
    convert([tmp_path / "sessions" / "s0"], small_config(tmp_path / "ds"), progress=False)
    dataset = load_dataset("local/converted", tmp_path / "ds")
    card = str(create_lerobot_dataset_card(dataset_info=dataset.meta.info, repo_id="local/converted", **hub_card_kwargs(tmp_path / "ds")))
    assert "wrench_block.RR.<column>" in card and "Force samples kept" in card
    assert "umi-ft" in card and card.count("\n---\n") >= 1
