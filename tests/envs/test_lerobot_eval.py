"""``lerobot-eval --env.type=umift`` runs a (tiny, random) acp_umift policy end to end and writes its video."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path


def test_lerobot_eval_runs_on_the_umift_env(tmp_path, hf_home, tiny_policy_dir, tiny_policy_image):
    policy_dir = tiny_policy_dir
    output = tmp_path / "eval"
    command = [
        str(Path(sys.executable).with_name("lerobot-eval")),
        f"--policy.path={policy_dir}",
        "--policy.device=cpu",
        "--env.type=umift",
        "--env.task=WhiteboardWipe-v0",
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
