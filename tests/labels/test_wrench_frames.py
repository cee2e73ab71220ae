"""The wrenches' sensor frames travel from ``umift convert`` to ``umift label`` (data.wrench_frames).

A public zarr buffer holds its wrenches in the public pipeline's sensor frames, where a squeeze is
``Fy`` and the sensors' ``x`` axes lie along the tool's ``z``. Labelled with this project's mounts
(grasp axis ``Fz``), the same numbers read as no squeeze and no push: the labels would be wrong
with no error.
"""

from __future__ import annotations

import dataclasses
import json
import logging

import numpy as np
import pytest

from lerobot_umift.cli import main as umift
from lerobot_umift.control.fingers import FingerGeometry
from lerobot_umift.data.converter import ConversionError, ConvertConfig, convert
from lerobot_umift.data.wrench_frames import WRENCH_FRAMES_PATH, WrenchFramesError, recorded_wrench_frames
from lerobot_umift.data.zarr_source import write_replay_buffer
from lerobot_umift.recording.session import write_session
from lerobot_umift.recording.synthetic import synthetic_session

H, W = 48, 64
SQUEEZE_N = 10.0
PUSH_N = 20.0


def public_frame_session(seed: int):
    """A session whose fingers squeeze SQUEEZE_N and push PUSH_N along the tool's z, in the public frames."""
    session = synthetic_session(duration_s=1.5, seed=seed, start_s=3000.0 + 50 * seed)
    public = FingerGeometry.public_pipeline()
    left, right = np.zeros_like(session.wrench_left), np.zeros_like(session.wrench_right)
    left[:, public.grasp_axis_index] = right[:, public.grasp_axis_index] = -SQUEEZE_N  # compression reads negative
    # Each sensor's x axis lies along the tool's z (left +z, right -z): half the push on each.
    left_x, right_x = public.left.tcp_R_sensor[:, 0], public.right.tcp_R_sensor[:, 0]
    np.testing.assert_allclose(left_x, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(right_x, [0, 0, -1], atol=1e-12)
    left[:, 0], right[:, 0] = PUSH_N / 2, -PUSH_N / 2
    return dataclasses.replace(session, wrench_left=left, wrench_right=right)


def label_stats(root):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    action = np.stack([f["action"].numpy() for f in LeRobotDataset("local/labelled", root=root)])
    return action[:, 18], action[:, 20]  # stiffness, grasp force


@pytest.fixture()
def public_buffer(tmp_path):
    sessions = [public_frame_session(seed) for seed in range(2)]
    return write_replay_buffer(tmp_path / "public.zarr", sessions, [s.world_T_camera for s in sessions])


def test_a_converted_public_buffer_is_labelled_in_the_public_frames(tmp_path, hf_home, public_buffer, caplog):
    raw = tmp_path / "raw"
    assert umift(["convert", str(public_buffer), "--repo-id", "local/raw", "--root", str(raw), "--image-height", str(H),
                  "--image-width", str(W), "--no-progress"]) == 0
    assert recorded_wrench_frames(raw) == "public"
    assert "a squeeze reads negative Fy" in (raw / "README.md").read_text()

    assert umift(["label", "local/raw", "--root", str(raw), "--output-repo-id", "local/labelled",
                  "--output-root", str(tmp_path / "auto")]) == 0
    stiffness, grasp = label_stats(tmp_path / "auto")
    np.testing.assert_allclose(grasp, SQUEEZE_N, atol=1e-3)
    np.testing.assert_allclose(stiffness, 200.0, atol=1e-3)  # the 20 N push is firm contact: k_min
    assert recorded_wrench_frames(tmp_path / "auto") == "public"  # the labelled copy keeps the record

    # The same numbers through this project's mounts: no squeeze, no push, and a warning that says so.
    with caplog.at_level(logging.WARNING):
        assert umift(["label", "local/raw", "--root", str(raw), "--output-repo-id", "local/labelled",
                      "--output-root", str(tmp_path / "forced"), "--wrench-frames", "umift"]) == 0
    assert "records its wrenches in the 'public' frames" in caplog.text
    stiffness, grasp = label_stats(tmp_path / "forced")
    np.testing.assert_allclose(grasp, 0.0, atol=1e-3)
    np.testing.assert_allclose(stiffness, 3000.0, atol=1e-3)


def test_label_names_the_fix_for_an_unreadable_record_and_writes_nothing(tmp_path, hf_home, public_buffer, capsys):
    raw = tmp_path / "raw"
    convert([public_buffer], ConvertConfig(repo_id="local/raw", root=str(raw), image_height=H, image_width=W), progress=False)
    (raw / WRENCH_FRAMES_PATH).write_text('{"wrench_frames": "cad"}')
    assert umift(["label", "local/raw", "--root", str(raw), "--output-repo-id", "local/labelled",
                  "--output-root", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("umift label: ") and err[-1].endswith("choose one of umift, public")
    assert not (tmp_path / "out").exists()


def test_handheld_sessions_are_recorded_in_this_projects_frames(tmp_path, hf_home):
    write_session(tmp_path / "sessions" / "s0", synthetic_session(duration_s=1.0, seed=0, start_s=1000.0))
    root = tmp_path / "raw"
    convert([tmp_path / "sessions"], ConvertConfig(repo_id="local/raw", root=str(root), image_height=H, image_width=W), progress=False)
    assert json.loads((root / WRENCH_FRAMES_PATH).read_text())["wrench_frames"] == "umift"
    assert "a squeeze reads negative Fz" in (root / "README.md").read_text()


def test_mixing_a_public_buffer_with_handheld_sessions_is_refused_before_writing(tmp_path, hf_home, public_buffer):
    write_session(tmp_path / "sessions" / "s0", synthetic_session(duration_s=1.0, seed=0, start_s=1000.0))
    root = tmp_path / "mixed"
    with pytest.raises(ConversionError, match="convert them into two datasets"):
        convert([public_buffer, tmp_path / "sessions"], ConvertConfig(repo_id="local/m", root=str(root), image_height=H,
                                                                       image_width=W), progress=False)
    assert not root.exists()


def test_an_unreadable_record_names_the_fix(tmp_path):
    path = tmp_path / WRENCH_FRAMES_PATH
    path.parent.mkdir(parents=True)
    path.write_text('{"wrench_frames": "cad"}')
    with pytest.raises(WrenchFramesError, match="choose one of umift, public"):
        recorded_wrench_frames(tmp_path)
    path.write_text("not json")
    with pytest.raises(WrenchFramesError, match='"wrench_frames": "public"'):
        recorded_wrench_frames(tmp_path)
