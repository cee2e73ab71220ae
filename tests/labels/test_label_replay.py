"""The ACP labels of simulated demonstrations carry the task: replayed open loop from the same seeds, they succeed.

This is the ceiling of every policy trained on them. The DP baseline's position-only action, replayed
the same way, fails as in the paper (no press force, no grasp force).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import lerobot_umift.sim  # noqa: F401 - registers the envs
from lerobot_umift.data.sim_record import DEFAULT_TAIL_STEPS, sim_record
from lerobot_umift.labels.dataset import label_dataset

TASKS = ("WhiteboardWipe-v0", "SkewerZucchini-v0", "BulbInsertion-v0")


def _replay(task: str, seed: int, actions: np.ndarray, action_mode: str) -> dict:
    """Step the env with the label of the next frame at each step (the recorded pose leads the command by one step)."""
    env = gym.make(f"gym_umift/{task}", cameras=False, action_mode=action_mode, disable_env_checker=True).unwrapped
    try:
        env.reset(seed=seed)
        info: dict = {}
        for t in range(len(actions)):
            _, _, terminated, _, info = env.step(actions[min(t + 1, len(actions) - 1)])
            if terminated:
                break
        return info
    finally:
        env.close()


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    """One demonstration per task, recorded and labelled: {task: (seed, acp actions, position actions, report)}."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out = {}
    home = tmp_path_factory.mktemp("hf")
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("HF_HOME", str(home))
        monkeypatch.setenv("HF_LEROBOT_HOME", str(home / "lerobot"))
        for task in TASKS:
            out[task] = _record_and_label(task, tmp_path_factory.mktemp(task), LeRobotDataset)
    return out


def _record_and_label(task: str, root, dataset_class):
    """Record one expert demonstration of ``task`` under ``root``, label it, read its actions back."""
    _, report = sim_record(task, None, 1, "local/raw", str(root / "raw"), image_size=32, progress=False)
    label_dataset("local/raw", root / "raw", "local/labelled", root / "labelled")
    table = dataset_class("local/labelled", root=root / "labelled").hf_dataset.with_format("numpy")
    return report.kept_seeds[0], np.asarray(table["action"]), np.asarray(table["action.position"]), report


@pytest.mark.parametrize("task", TASKS)
def test_acp_labels_replayed_from_the_seed_succeed(labelled, task):
    seed, acp, _, report = labelled[task]
    # the demonstration goes on for the tail (1 s) after its first success
    assert report.steps[0] - report.success_steps[0] == DEFAULT_TAIL_STEPS
    info = _replay(task, seed, acp, "acp")
    assert info["is_success"], f"{task}: the labels replayed from seed {seed} did not succeed: {info}"


@pytest.mark.parametrize("task", TASKS)
def test_position_only_labels_fail_like_the_dp_baseline(labelled, task):
    seed, _, position, _ = labelled[task]
    info = _replay(task, seed, position, "position")
    assert not info["is_success"]
