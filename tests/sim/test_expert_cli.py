"""``umift sim-expert``: prints the success rate, writes an mp4 and a still; bad names list the valid ones."""

from __future__ import annotations

import cv2
import pytest

from lerobot_umift.cli import main
from lerobot_umift.sim.gl import select_gl_backend
from lerobot_umift.sim.tasks import UnknownNameError


def test_sim_expert_prints_success_rate_and_writes_video(tmp_path, capsys):
    video = tmp_path / "wipe.mp4"
    assert main(["sim-expert", "--task", "WhiteboardWipe-v0", "--episodes", "1", "--seed", "4", "--image-size", "32", "--video", str(video)]) == 0
    out = capsys.readouterr().out
    assert "success 1/1 = 100 %" in out
    capture = cv2.VideoCapture(str(video))
    frames = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    capture.release()
    assert frames > 30
    assert cv2.imread(str(video.with_suffix(".png"))).shape[2] == 3


def test_sim_expert_unknown_task_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="WhiteboardWipe-v0"):
        main(["sim-expert", "--task", "Juggling-v0", "--episodes", "1"])


def test_sim_expert_takes_expert_settings_and_names_a_wrong_one(capsys):
    """The aligned bulb approach is slower: its episode takes more steps than the default's on the same seed."""
    args = ["sim-expert", "--task", "BulbInsertion-v0", "--episodes", "1", "--seed", "3", "--no-cameras", "--video", ""]
    steps = {}
    for name, settings in (("direct", []), ("align", ["--expert-setting", "align_first=1"])):
        assert main([*args, *settings]) == 0
        line = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("episode"))
        assert "success" in line
        steps[name] = int(line.split("steps")[1].split()[0])
    assert steps["align"] > steps["direct"] + 5
    assert main([*args, "--expert-setting", "search_force_n=-1"]) == 2
    assert "BulbExpertConfig.search_force_n must be positive" in capsys.readouterr().err


def test_gl_backend_respects_the_users_choice(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert select_gl_backend() == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    assert select_gl_backend() in ("egl", "osmesa")
