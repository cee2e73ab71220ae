"""Scaling eval across processes: `--eval.use_async_envs=true` builds gymnasium's AsyncVectorEnv; it must match the sync one."""

from __future__ import annotations

import numpy as np
from lerobot.envs.factory import make_env_config
from lerobot.utils.import_utils import register_third_party_plugins

register_third_party_plugins()


def hold_actions(observation) -> np.ndarray:
    """Stay put, stiffly: reference = virtual = the current TCP pose."""
    state = observation["agent_pos"]
    pose9, width = state[:, :9], state[:, 9:10]
    stiffness = np.full((len(state), 1), 3000.0)
    return np.concatenate([pose9, pose9, stiffness, width, np.zeros_like(width)], axis=1).astype(np.float32)


def roll(vec, seeds, steps=3):
    observation, _ = vec.reset(seed=seeds)
    frames = [observation["agent_pos"].copy()]
    for _ in range(steps):
        observation, _, _, _, info = vec.step(hold_actions(observation))
        frames.append(observation["agent_pos"].copy())
        assert "is_success" in info
    vec.close()
    return np.stack(frames), observation["pixels"]["rgb"]


def test_async_vector_env_matches_the_sync_one():
    config = make_env_config("umift", observation_height=32, observation_width=32)
    sync_states, sync_rgb = roll(config.create_envs(n_envs=2, use_async_envs=False)["umift"][0], [3, 4])
    async_states, async_rgb = roll(config.create_envs(n_envs=2, use_async_envs=True)["umift"][0], [3, 4])
    assert async_rgb.shape == (2, 32, 32, 3)
    np.testing.assert_array_equal(async_rgb, sync_rgb)  # the same scenes, rendered in the worker processes
    np.testing.assert_allclose(async_states, sync_states, atol=1e-6)
    assert not np.allclose(sync_states[0, 0], sync_states[0, 1])  # two seeds, two different episodes
