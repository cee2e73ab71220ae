"""The robot starts from a home pose fixed in its base frame, as a real robot does: the table's height
(the training jitter, the ``table_height`` scenario) is seen by the wrist camera, not hidden by a start
that moves with the table."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_umift.sim.env import UmiftEnv


def first_frame(task: str, scenario: str, seed: int, size: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """(TCP position in the world, wrist depth in mm) right after reset."""
    env = UmiftEnv(task, scenario=scenario, observation_height=size, observation_width=size)
    try:
        observation, _ = env.reset(seed=seed)
        return observation["agent_pos"][:3].astype(float), observation["depth"][..., 0].astype(float)
    finally:
        env.close()


@pytest.mark.parametrize("task", ["WhiteboardWipe-v0", "BulbInsertion-v0"])
def test_a_lower_table_is_seen_lower_from_the_same_start(task):
    normal_tcp, normal_depth = first_frame(task, "normal", seed=3)
    low_tcp, low_depth = first_frame(task, "table_height", seed=3)
    # the start is where the robot's home pose is, whatever the table does
    assert abs(normal_tcp[2] - low_tcp[2]) < 0.003
    # the table is 4-6 cm further away in the camera: the median depth of the view grows by about that
    # (before, the start followed the table and both views were the same to 0.01 mm)
    grown = float(np.median(low_depth) - np.median(normal_depth))
    assert 30.0 < grown < 70.0, grown


def test_the_start_does_not_follow_the_training_jitter_of_the_table():
    starts, tables = [], []
    for seed in range(4):
        env = UmiftEnv("SkewerZucchini-v0", cameras=False)
        observation, _ = env.reset(seed=seed)
        task = env.task_impl
        # the TCP's start height, less where the slice sits in the grasp (a per-episode jitter of its own)
        starts.append(float(observation["agent_pos"][2]) - float(task.grasp_offset_tcp[2]))
        tables.append(task.table_top_z)
        env.close()
    assert max(tables) - min(tables) > 0.005  # the table moves by up to +-1 cm ...
    assert max(starts) - min(starts) < 0.001  # ... the start does not (it followed the table before)
