"""Offline phone exports: pose JSON (poseTimes/poseTransforms), RGB video or frames, depth frames; and their conversion."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from lerobot_umift.recording.session import write_session
from lerobot_umift.recording.synthetic import synthetic_session
from lerobot_umift.sensors.iphone.export import PhoneExportError, read_phone_export


def export_folder(tmp_path, session, column_major: bool = False, frames: bool = False):
    """An app-style export: one pose per RGB frame (no rgb times file), depth as .npy / 16-bit PNG frames."""
    folder = tmp_path / "export"
    folder.mkdir()
    transforms = session.world_T_camera[: len(session.rgb)]
    dump = np.transpose(transforms, (0, 2, 1)) if column_major else transforms
    times = session.rgb_times_s
    (folder / "ARKitPoses.json").write_text(json.dumps({"poseTimes": times.tolist(), "poseTransforms": dump.reshape(-1, 16).tolist(),
                                                        "depthTimes": session.depth_times_s.tolist()}))
    if frames:
        (folder / "rgb").mkdir()
        for i, rgb in enumerate(session.rgb):
            cv2.imwrite(str(folder / "rgb" / f"{i:05d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    else:
        video = cv2.VideoWriter(str(folder / "capture.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 60, session.rgb.shape[2:0:-1])
        for rgb in session.rgb:
            video.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        video.release()
    (folder / "depth").mkdir()
    for i, depth in enumerate(session.depth_m):
        if i % 2:
            np.save(folder / "depth" / f"{i:05d}.npy", depth)
        else:
            cv2.imwrite(str(folder / "depth" / f"{i:05d}.png"), np.round(depth * 1000).astype(np.uint16))
    return folder


@pytest.mark.parametrize("column_major, frames", [(False, False), (True, True)])
def test_an_app_export_reads_back(tmp_path, column_major, frames):
    session = synthetic_session(duration_s=0.5)
    export = read_phone_export(export_folder(tmp_path, session, column_major, frames))
    assert np.allclose(export.world_T_camera, session.world_T_camera[: len(session.rgb)])
    assert np.array_equal(export.rgb_times_s, session.rgb_times_s)  # one pose per frame: the pose times
    assert export.rgb.shape == session.rgb.shape
    if frames:
        assert np.array_equal(export.rgb, session.rgb)
    assert np.allclose(export.depth_m, session.depth_m, atol=1e-3)  # PNG frames hold millimetres
    assert np.array_equal(export.depth_times_s, session.depth_times_s)


def test_missing_parts_name_the_file_to_add(tmp_path):
    session = synthetic_session(duration_s=0.5)
    folder = export_folder(tmp_path, session)
    shutil.rmtree(folder / "depth")
    with pytest.raises(PhoneExportError, match="no depth"):
        read_phone_export(folder)
    (folder / "ARKitPoses.json").write_text(json.dumps({"poseTimes": [0.0], "poseTransforms": [np.eye(4).reshape(-1).tolist()]}))
    with pytest.raises(PhoneExportError, match="add rgb_times.json"):
        read_phone_export(folder)
    (folder / "ARKitPoses.json").unlink()
    with pytest.raises(PhoneExportError, match="poseTimes and poseTransforms"):
        read_phone_export(folder)


def test_a_session_with_an_app_export_converts(tmp_path, hf_home):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_umift.data.converter import ConvertConfig, convert

    session = synthetic_session(duration_s=1.2)
    recorded = write_session(tmp_path / "recorded", session)
    # The user's folder: the CoinFT CSVs and width of the recording, the phone's own export, no session.json.
    user = tmp_path / "user_session"
    user.mkdir()
    for name in ("coinft_left.csv", "coinft_right.csv", "gripper_width.csv"):
        shutil.copy(recorded / name, user / name)
    shutil.move(export_folder(tmp_path, session, frames=True), user / "phone")
    summary = convert([user], ConvertConfig(repo_id="local/export", root=str(tmp_path / "ds"), image_height=48, image_width=64), progress=False)
    assert summary.saved[0].frames >= 10 and summary.saved[0].dropped_force_samples == 0
    assert LeRobotDataset("local/export", root=tmp_path / "ds").num_frames == summary.saved[0].frames


def test_depth_times_that_do_not_match_the_frames_are_refused(tmp_path):
    session = synthetic_session(duration_s=0.5)
    folder = export_folder(tmp_path, session)
    shutil.rmtree(folder / "depth")
    depth = session.depth_m
    np.savez(folder / "depth.npz", depth_m=depth, times=session.depth_times_s[:2])
    with pytest.raises(PhoneExportError, match=f"{len(depth)} depth frames but 2 times"):
        read_phone_export(folder)


def test_frames_without_times_take_the_pose_times_with_a_warning(tmp_path, caplog):
    session = synthetic_session(duration_s=0.5)
    folder = export_folder(tmp_path, session)
    with caplog.at_level("WARNING"):
        export = read_phone_export(folder)
    assert np.array_equal(export.rgb_times_s, session.rgb_times_s)
    assert any("no rgb times" in record.getMessage() for record in caplog.records)
