"""Execution noise (DART-style demonstrations): the offset process, the wrapped expert, and `umift sim-record` with it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lerobot_umift.features import ACP_ACTION_SLICES
from lerobot_umift.sim.experts import WipeExpert
from lerobot_umift.sim.experts.noise import ExecutionNoiseConfig, NoisyExpert, ou_step


def test_offset_keeps_its_std_and_decays_over_tau():
    config = ExecutionNoiseConfig(sigma_m=0.003, tau_s=0.5)
    rng = np.random.default_rng(0)
    offset, samples = np.zeros(3), []
    for _ in range(40_000):
        offset = ou_step(offset, 0.1, config, rng)
        samples.append(offset)
    samples = np.array(samples[1000:])
    np.testing.assert_allclose(samples.std(axis=0), 0.003, rtol=0.05)
    lag1 = [np.corrcoef(samples[:-1, i], samples[1:, i])[0, 1] for i in range(3)]
    np.testing.assert_allclose(lag1, math.exp(-0.1 / 0.5), atol=0.02)
    lag5 = np.corrcoef(samples[:-5, 0], samples[5:, 0])[0, 1]
    assert lag5 == pytest.approx(math.exp(-1.0), abs=0.03)  # 1/e after tau


def test_noisy_expert_moves_both_positions_by_one_offset_and_nothing_else(wipe_env):
    wipe_env.reset(seed=3)
    plain, noisy = WipeExpert(seed=3), NoisyExpert(WipeExpert(seed=3), ExecutionNoiseConfig(sigma_m=0.004), seed=3)
    plain.reset(wipe_env)
    noisy.reset(wipe_env)
    reference, virtual = ACP_ACTION_SLICES["reference_pose9"], ACP_ACTION_SLICES["virtual_pose9"]
    offsets = []
    for _ in range(20):  # the env is not stepped: both experts see the same state and plan the same path
        a, b = plain.act(), noisy.act()
        shift = b[reference][:3] - a[reference][:3]
        np.testing.assert_allclose(b[virtual][:3] - a[virtual][:3], shift, atol=1e-12)
        np.testing.assert_array_equal(b[reference][3:], a[reference][3:])
        np.testing.assert_array_equal(b[virtual][3:], a[virtual][3:])
        np.testing.assert_array_equal(b[18:], a[18:])  # stiffness, width, grasp force
        offsets.append(shift)
    offsets = np.array(offsets)
    assert np.abs(offsets).max() > 5e-4 and np.abs(offsets).max() < 0.02
    assert np.linalg.norm(offsets[0]) < np.linalg.norm(offsets).max()  # starts near zero, then drifts


def test_zero_noise_is_the_plain_expert(wipe_env):
    wipe_env.reset(seed=1)
    plain, wrapped = WipeExpert(seed=1), NoisyExpert(WipeExpert(seed=1), ExecutionNoiseConfig(sigma_m=0.0), seed=1)
    plain.reset(wipe_env)
    wrapped.reset(wipe_env)
    for _ in range(5):
        np.testing.assert_array_equal(plain.act(), wrapped.act())


@pytest.mark.parametrize(("sigma_m", "tau_s", "flag"), [(-0.001, 0.5, "--execution-noise-mm"), (0.2, 0.5, "--execution-noise-mm"),
                                                        (0.002, 0.0, "--execution-noise-tau-s"), (float("nan"), 0.5, "--execution-noise-mm")])
def test_bad_noise_settings_name_the_flag(sigma_m, tau_s, flag):
    with pytest.raises(ValueError, match=flag):
        ExecutionNoiseConfig(sigma_m=sigma_m, tau_s=tau_s)


def _tcp_positions(repo_id: str, root) -> np.ndarray:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    states = LeRobotDataset(repo_id, root=root).hf_dataset.with_format("numpy")["observation.state"]
    return np.asarray(states)[:, :3]


def test_sim_record_with_execution_noise_leaves_the_expert_path_and_still_succeeds(tmp_path, hf_home, capsys):
    import re

    from lerobot_umift.cli import main as umift

    common = ["sim-record", "--episodes", "1", "--image-size", "32"]
    noisy = ["--seed", "4", "--repo-id", "local/noisy", "--root", str(tmp_path / "noisy"), "--execution-noise-mm", "3"]
    assert umift([*common, *noisy]) == 0
    out = capsys.readouterr().out
    assert "episodes: 1 saved" in out  # only a demonstration the expert still finished is kept
    replaced = int(re.search(r"failed and replaced: (\d+)", out).group(1))
    seed = 4 + replaced  # a failed seed is replaced by the next one
    assert umift([*common, "--seed", str(seed), "--repo-id", "local/plain", "--root", str(tmp_path / "plain")]) == 0
    plain, perturbed = _tcp_positions("local/plain", tmp_path / "plain"), _tcp_positions("local/noisy", tmp_path / "noisy")
    n = min(len(plain), len(perturbed))
    deviation = np.linalg.norm(plain[:n] - perturbed[:n], axis=1)
    assert deviation[0] < 0.006  # same seed, same start (the first frame already holds a step of the offset)
    assert 1e-3 < deviation.max() < 0.03  # millimetres off the path, not centimetres


def test_sim_record_rejects_bad_noise_before_writing_anything(tmp_path, hf_home):
    from lerobot_umift.cli import main as umift

    root = tmp_path / "never"
    with pytest.raises(ValueError, match="--execution-noise-tau-s"):
        umift(["sim-record", "--episodes", "1", "--repo-id", "local/never", "--root", str(root), "--execution-noise-tau-s", "-1"])
    assert not root.exists()
