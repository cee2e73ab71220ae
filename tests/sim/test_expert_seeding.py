"""An expert episode depends on its seed alone: what was recorded before it changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_umift.sim.experts import EXPERTS, WipeExpert
from lerobot_umift.sim.experts.noise import ExecutionNoiseConfig, NoisyExpert


def _actions(expert, env, steps: int = 12) -> np.ndarray:
    """The expert's actions with the env held still (so two experts see the same state)."""
    return np.array([expert.act() for _ in range(steps)])


def _reset(env, expert, seed: int | None, env_seed: int) -> None:
    env.reset(seed=env_seed)
    expert.reset(env, seed=seed)


@pytest.mark.parametrize("task", sorted(EXPERTS))
def test_an_episode_seed_gives_the_same_draws_whatever_came_before(task):
    from lerobot_umift.sim.env import UmiftEnv

    env = UmiftEnv(task, cameras=False)
    try:
        after_another = EXPERTS[task](seed=0)
        _reset(env, after_another, seed=4, env_seed=4)
        _actions(after_another, env)
        _reset(env, after_another, seed=5, env_seed=5)
        second_of_two = _actions(after_another, env)

        alone = EXPERTS[task](seed=123)  # the constructor's seed no longer matters once reset is seeded
        _reset(env, alone, seed=5, env_seed=5)
        np.testing.assert_array_equal(_actions(alone, env), second_of_two)

        streaming = EXPERTS[task](seed=0)  # without a seed the draws go on from the constructor's generator
        _reset(env, streaming, seed=None, env_seed=4)
        _reset(env, streaming, seed=None, env_seed=5)
        assert not np.array_equal(_actions(streaming, env), second_of_two)
    finally:
        env.close()


def test_execution_noise_of_an_episode_is_its_seed_alone(wipe_env):
    config = ExecutionNoiseConfig(sigma_m=0.003)
    after_another = NoisyExpert(WipeExpert(seed=0), config, seed=0)
    _reset(wipe_env, after_another, seed=4, env_seed=4)
    _actions(after_another, wipe_env)
    _reset(wipe_env, after_another, seed=5, env_seed=5)
    second_of_two = _actions(after_another, wipe_env)

    alone = NoisyExpert(WipeExpert(seed=9), config, seed=9)
    _reset(wipe_env, alone, seed=5, env_seed=5)
    np.testing.assert_array_equal(_actions(alone, wipe_env), second_of_two)

    offsets_differ = NoisyExpert(WipeExpert(seed=9), config, seed=9)
    _reset(wipe_env, offsets_differ, seed=6, env_seed=5)  # same scene, another episode seed
    assert not np.array_equal(_actions(offsets_differ, wipe_env), second_of_two)


def _episode_columns(repo_id: str, root, episode: int) -> dict[str, np.ndarray]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    table = LeRobotDataset(repo_id, root=root).hf_dataset.with_format("numpy")
    rows = np.asarray(table["episode_index"]) == episode
    return {key: np.asarray(table[key])[rows] for key in ("observation.state", "action")}


def test_sim_record_gives_an_episode_again_from_its_seed_alone(tmp_path, hf_home):
    from lerobot_umift.data.sim_record import sim_record

    def record(seed: int, episodes: int, name: str):
        return sim_record("WhiteboardWipe-v0", None, episodes, f"local/{name}", str(tmp_path / name), image_size=32,
                          seed=seed, progress=False, execution_noise=ExecutionNoiseConfig(sigma_m=0.003))[1]

    second_seed = record(4, 2, "two").kept_seeds[1]
    assert record(second_seed, 1, "one").kept_seeds == [second_seed]
    second, alone = _episode_columns("local/two", tmp_path / "two", 1), _episode_columns("local/one", tmp_path / "one", 0)
    for key in second:
        np.testing.assert_array_equal(second[key], alone[key], err_msg=key)
