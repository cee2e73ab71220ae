"""Execution noise (DART-style demonstrations): the offset process, the wrapped expert, and `umift sim-record` with it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lerobot_umift.features import ACP_ACTION_SLICES
from lerobot_umift.sim.experts import WipeExpert
from lerobot_umift.geometry.poses import rotation_from_rows
from lerobot_umift.sim.experts.noise import ExecutionNoiseConfig, NoisyExpert, ou_step, yawed_rows


def test_offset_keeps_its_std_and_decays_over_tau():
    config = ExecutionNoiseConfig(sigma_m=0.003, tau_s=0.5)
    rng = np.random.default_rng(0)
    offset, samples = np.zeros(3), []
    for _ in range(40_000):
        offset = ou_step(offset, 0.1, config.sigma_m, config.tau_s, rng)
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


def _yaw_deg(rows6: np.ndarray) -> float:
    rotation = rotation_from_rows(rows6)
    return math.degrees(math.atan2(rotation[1, 0], rotation[0, 0]))


def test_yawed_rows_turn_about_the_world_vertical_only():
    down = np.array([1.0, 0.0, 0.0, 0.0, -1.0, 0.0])  # the wiping expert's grasp orientation, TCP z down
    turned = yawed_rows(down, math.radians(10.0))
    rotation = rotation_from_rows(turned)
    assert _yaw_deg(turned) - _yaw_deg(down) == pytest.approx(10.0, abs=1e-9)
    np.testing.assert_allclose(rotation[:, 2], rotation_from_rows(down)[:, 2], atol=1e-12)  # the approach axis stays
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)


def test_yaw_noise_turns_both_orientations_and_leaves_the_position_offsets_as_they_were(wipe_env):
    wipe_env.reset(seed=3)
    positions_only = NoisyExpert(WipeExpert(seed=3), ExecutionNoiseConfig(sigma_m=0.004), seed=3)
    with_yaw = NoisyExpert(WipeExpert(seed=3), ExecutionNoiseConfig(sigma_m=0.004, sigma_yaw_rad=math.radians(5.0)), seed=3)
    positions_only.reset(wipe_env)
    with_yaw.reset(wipe_env)
    reference, virtual = ACP_ACTION_SLICES["reference_pose9"], ACP_ACTION_SLICES["virtual_pose9"]
    yaws = []
    for _ in range(30):
        a, b = positions_only.act(), with_yaw.act()
        np.testing.assert_array_equal(b[reference][:3], a[reference][:3])  # the position stream is untouched by yaw
        np.testing.assert_array_equal(b[virtual][:3], a[virtual][:3])
        np.testing.assert_array_equal(b[18:], a[18:])
        turn = _yaw_deg(b[reference][3:]) - _yaw_deg(a[reference][3:])
        assert _yaw_deg(b[virtual][3:]) - _yaw_deg(a[virtual][3:]) == pytest.approx(turn, abs=1e-9)
        np.testing.assert_allclose(rotation_from_rows(b[reference][3:])[:, 2], rotation_from_rows(a[reference][3:])[:, 2],
                                   atol=1e-12)  # yaw only: the felt stays flat
        yaws.append(turn)
    assert 0.3 < np.abs(yaws).max() < 20.0 and abs(yaws[0]) < np.abs(yaws).max()  # degrees, drifting from zero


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


@pytest.mark.parametrize("yaw_deg", [-1.0, 45.0, float("inf")])
def test_bad_yaw_noise_names_the_flag(yaw_deg):
    with pytest.raises(ValueError, match="--execution-noise-deg"):
        ExecutionNoiseConfig(sigma_yaw_rad=math.radians(yaw_deg))


def test_the_noise_says_what_it_adds():
    assert ExecutionNoiseConfig().describe() == "no execution noise"
    assert ExecutionNoiseConfig(sigma_m=0.003).describe() == "3 mm of execution noise (tau 0.5 s)"
    both = ExecutionNoiseConfig(sigma_m=0.003, sigma_yaw_rad=math.radians(5.0))
    assert both.describe() == "3 mm and 5 deg of execution noise (tau 0.5 s)" and both.enabled
    assert ExecutionNoiseConfig(sigma_yaw_rad=math.radians(5.0)).enabled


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


def test_sim_record_with_yaw_noise_turns_the_grasp_off_square(tmp_path, hf_home, capsys):
    import re

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_umift.cli import main as umift

    common = ["sim-record", "--episodes", "1", "--image-size", "32"]
    yawed = ["--seed", "4", "--repo-id", "local/yawed", "--root", str(tmp_path / "yawed"), "--execution-noise-deg", "5"]
    assert umift([*common, *yawed]) == 0
    out = capsys.readouterr().out
    seed = 4 + int(re.search(r"failed and replaced: (\d+)", out).group(1))
    assert umift([*common, "--seed", str(seed), "--repo-id", "local/square", "--root", str(tmp_path / "square")]) == 0

    def yaws(repo_id, root):
        states = np.asarray(LeRobotDataset(repo_id, root=root).hf_dataset.with_format("numpy")["observation.state"])
        return np.array([_yaw_deg(state[3:9]) for state in states]), states[:, :3]

    (square_yaw, square_xyz), (yawed_yaw, yawed_xyz) = yaws("local/square", tmp_path / "square"), yaws("local/yawed", tmp_path / "yawed")
    n = min(len(square_yaw), len(yawed_yaw))
    turn = np.abs(((yawed_yaw[:n] - square_yaw[:n]) + 90.0) % 180.0 - 90.0)
    assert 0.5 < turn.max() < 25.0  # degrees off the expert's orientation, not a flip
    assert np.linalg.norm(yawed_xyz[0] - square_xyz[0]) < 1e-3  # no position noise asked for: the same start
    card = (tmp_path / "yawed" / "README.md").read_text()
    assert "5 deg of execution noise" in card
