"""``lerobot-eval --env.type=umift`` runs a (tiny, random) acp_umift policy end to end on each task and writes its video."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


# one lerobot-eval run costs ~20 s on a CPU: the skewering one runs with the slow tests
@pytest.mark.parametrize(
    ("task", "scene"),
    [
        ("WhiteboardWipe-v0", "lab"),
        pytest.param("SkewerZucchini-v0", "lab", marks=pytest.mark.slow),
        ("BulbInsertion-v0", "wild_test"),
    ],
)
def test_lerobot_eval_runs_on_the_umift_env(tmp_path, hf_home, tiny_policy_dir, tiny_policy_image, task, scene):
    output = tmp_path / "eval"
    command = [
        str(Path(sys.executable).with_name("lerobot-eval")),
        f"--policy.path={tiny_policy_dir}",
        "--policy.device=cpu",
        "--env.type=umift",
        f"--env.task={task}",
        f"--env.scene={scene}",
        f"--env.observation_height={tiny_policy_image}",
        f"--env.observation_width={tiny_policy_image}",
        "--env.episode_length=4",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        f"--output_dir={output}",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads((output / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert (output / "videos" / "umift_0" / "eval_episode_0.mp4").stat().st_size > 0
