"""`lerobot-train --policy.type=acp_umift` on a real tiny labelled dataset, and the checkpoint it writes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from acp_helpers import TINY

from lerobot_umift import features as F

LEROBOT_TRAIN = Path(sys.executable).with_name("lerobot-train")


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    from lerobot_umift.labels.dataset import label_dataset
    from lerobot_umift.labels.synthetic import write_dataset

    base = tmp_path_factory.mktemp("acp_train")
    write_dataset(base / "raw", repo_id="local/raw", n_episodes=2, n_frames=24, image_size=32)
    label_dataset("local/raw", base / "raw", "local/labelled", base / "labelled")
    return base


def _flags(overrides: dict) -> list[str]:
    flags = []
    for key, value in {**TINY, **overrides}.items():
        if isinstance(value, tuple):
            value = "[" + ",".join(str(v) for v in value) + "]"
        elif isinstance(value, bool):
            value = str(value).lower()
        flags.append(f"--policy.{key}={value}")
    return flags


def _env(tmp_path):
    return {**os.environ, "HF_HOME": str(tmp_path / "hf"), "HF_LEROBOT_HOME": str(tmp_path / "hf" / "lerobot"),
            "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"}


def _train(tmp_path, dataset_root, repo_id, **overrides):
    env = _env(tmp_path)
    out = tmp_path / "out"
    command = [
        str(LEROBOT_TRAIN), "--policy.type=acp_umift", "--policy.push_to_hub=false", "--policy.device=cpu",
        f"--dataset.repo_id={repo_id}", f"--dataset.root={dataset_root}", "--steps=2", "--batch_size=2",
        "--num_workers=0", "--save_freq=2", f"--output_dir={out}", "--wandb.enable=false", *_flags(overrides),
    ]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    checkpoint = out / "checkpoints" / "000002" / "pretrained_model"
    for name in ("config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json"):
        assert (checkpoint / name).is_file(), name
    return checkpoint


def _load(checkpoint):
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    config = PreTrainedConfig.from_pretrained(checkpoint)
    policy = get_policy_class(config.type).from_pretrained(checkpoint)
    pre, post = make_pre_post_processors(config, pretrained_path=str(checkpoint))
    return policy, pre, post


@pytest.fixture(scope="module")
def acp_checkpoint(datasets, tmp_path_factory):
    return _train(tmp_path_factory.mktemp("acp_run"), datasets / "labelled", "local/labelled")


def test_lerobot_train_acp_writes_a_checkpoint_that_acts(datasets, acp_checkpoint):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    policy, pre, post = _load(acp_checkpoint)
    assert policy.config.variant == "acp" and policy.config.vision_backbone == "resnet18"
    dataset_fps = LeRobotDataset("local/labelled", root=datasets / "labelled").meta.fps
    assert policy.config.dataset_fps == dataset_fps  # what umift deploy holds --robot.fps to
    assert policy.config.dataset_tasks == list(LeRobotDataset("local/labelled", root=datasets / "labelled").meta.tasks.index)
    # Normalisation bounds come from the dataset's relative chunks: stiffness spans the label range.
    normalizer = policy.model.action_normalizer
    assert float(normalizer.low[18]) == pytest.approx(200.0, abs=1.0)
    assert float(normalizer.high[18]) == pytest.approx(3000.0, abs=1.0)
    assert float(normalizer.high[2] - normalizer.low[2]) < 0.2  # relative z within the demo's 5 cm descent

    sample = LeRobotDataset("local/labelled", root=datasets / "labelled")[10]
    observation = {k: v for k, v in sample.items() if k.startswith("observation.") and k != F.WRENCH_BLOCK_KEY}
    policy.eval()
    action = post(policy.select_action(pre(observation)))
    assert action.shape == (1, F.ACP_ACTION_DIM) and torch.all(torch.isfinite(action))
    assert 200.0 <= float(action[0, 18]) <= 3000.0


def test_lerobot_train_dp_baseline_on_the_raw_position_dataset(datasets, tmp_path):
    checkpoint = _train(tmp_path, datasets / "raw", "local/raw", variant="dp")
    policy, pre, post = _load(checkpoint)
    assert policy.config.output_features["action"].shape == (F.POSITION_ACTION_DIM,)
    state = torch.zeros(F.STATE_DIM)
    state[3] = state[7] = 1.0  # identity rotation rows
    observation = {
        "observation.state": state,
        F.RGB_KEY: torch.rand(3, 32, 32),
        F.DEPTH_KEY: torch.full((1, 32, 32), 300.0),
        F.WRENCH_WINDOW_KEY: torch.zeros(F.WRENCH_WINDOW_LENGTH, 12),
    }
    policy.eval()
    action = post(policy.select_action(pre(observation)))
    assert action.shape == (1, F.ACP_ACTION_DIM)
    np.testing.assert_allclose(action[0, 9:18].numpy(), action[0, 0:9].numpy())
    assert float(action[0, 20]) == 0.0


def test_lerobot_train_fine_tunes_a_checkpoint_with_the_pose_left_in_metres(datasets, acp_checkpoint, tmp_path):
    """``--policy.path`` without ``--resume`` rebuilds the normaliser with every statistic of the dataset."""
    out = tmp_path / "fine_tuned"
    command = [
        str(LEROBOT_TRAIN), f"--policy.path={acp_checkpoint}", "--policy.push_to_hub=false", "--policy.device=cpu",
        "--dataset.repo_id=local/labelled", f"--dataset.root={datasets / 'labelled'}", "--steps=2", "--batch_size=2",
        "--num_workers=0", "--save_freq=2", f"--output_dir={out}", "--wandb.enable=false",
    ]
    result = subprocess.run(command, env=_env(tmp_path), capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    policy, pre, post = _load(out / "checkpoints" / "000002" / "pretrained_model")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    sample = LeRobotDataset("local/labelled", root=datasets / "labelled")[10]
    observation = {k: v for k, v in sample.items() if k.startswith("observation.") and k != F.WRENCH_BLOCK_KEY}
    processed = pre(dict(observation))
    torch.testing.assert_close(processed["observation.state"][0], observation["observation.state"], rtol=0, atol=0)
    stats = LeRobotDataset("local/labelled", root=datasets / "labelled").meta.stats[F.WRENCH_WINDOW_KEY]
    expected = (observation[F.WRENCH_WINDOW_KEY] - torch.as_tensor(stats["mean"]).float()) / (
        torch.as_tensor(stats["std"]).float() + 1e-8
    )
    torch.testing.assert_close(processed[F.WRENCH_WINDOW_KEY].reshape(expected.shape), expected, atol=1e-4, rtol=1e-4)
    policy.eval()
    action = post(policy.select_action(processed))
    assert action.shape == (1, F.ACP_ACTION_DIM) and torch.all(torch.isfinite(action))


def test_a_resumed_training_goes_on_from_the_trained_weights(datasets, tmp_path):
    """``lerobot-train --resume=true`` from a checkpoint: its ``training_state`` holds the optimised weights
    beside the average the model holds, and the resumed run writes both again (they used to restart from the
    average). Which weights a resume loads is ``test_a_training_checkpoint_resumes_the_trained_weights_not_the_average``."""
    from safetensors.torch import load_file

    env = _env(tmp_path)
    out = tmp_path / "run"
    command = [
        str(LEROBOT_TRAIN), "--policy.type=acp_umift", "--policy.push_to_hub=false", "--policy.device=cpu",
        "--dataset.repo_id=local/labelled", f"--dataset.root={datasets / 'labelled'}", "--steps=2", "--batch_size=2",
        "--num_workers=0", "--save_freq=2", f"--output_dir={out}", "--wandb.enable=false", "--seed=3",
        # no warm-up and a large rate, so that the weights leave their (lagging) average within 2 steps
        *_flags({"ema_power": 0.5, "scheduler_warmup_steps": 0, "optimizer_lr": 1e-2}),
    ]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    step = out / "checkpoints" / "000002"
    trained = load_file(step / "training_state" / "acp_umift_trained_weights.safetensors")
    average = load_file(step / "pretrained_model" / "model.safetensors")
    assert trained.keys() == average.keys()
    assert any(not torch.allclose(trained[k], average[k]) for k in trained if trained[k].is_floating_point())
    command = [
        str(LEROBOT_TRAIN), f"--config_path={out / 'checkpoints' / 'last' / 'pretrained_model' / 'train_config.json'}",
        "--resume=true", "--steps=4",
    ]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    resumed = load_file(out / "checkpoints" / "000004" / "training_state" / "acp_umift_trained_weights.safetensors")
    assert any(not torch.equal(resumed[k], trained[k]) for k in resumed if resumed[k].is_floating_point())


def test_lerobot_eval_runs_the_checkpoint_in_the_wiping_sim(acp_checkpoint, tmp_path):
    pytest.importorskip("lerobot_env_umift")
    out = tmp_path / "eval"
    command = [
        str(LEROBOT_TRAIN.with_name("lerobot-eval")), f"--policy.path={acp_checkpoint}", "--env.type=umift",
        "--env.task=WhiteboardWipe-v0", "--env.observation_height=32", "--env.observation_width=32",
        "--env.episode_length=6", "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false",
        "--policy.device=cpu", f"--output_dir={out}",
    ]
    result = subprocess.run(command, env=_env(tmp_path), capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    assert list((out / "videos").rglob("*.mp4")), "lerobot-eval wrote no video"
    assert (out / "eval_info.json").is_file()


def test_probe_policy_reports_fit_and_what_moves_the_actions(datasets, acp_checkpoint):
    from lerobot_umift.evaluation.probe import IMAGES, POSE_HISTORY, WRENCH, probe_policy

    report = probe_policy(acp_checkpoint, "local/labelled", datasets / "labelled", samples=6)
    assert report.samples == 6
    assert set(report.sensitivity_m) == {IMAGES, POSE_HISTORY, WRENCH}
    # A random-init network reads its images and forces: swapping them moves the actions.
    assert report.sensitivity_m[IMAGES] > 0 and report.sensitivity_m[WRENCH] > 0
    assert report.label_spread_m > 0 and np.isfinite(report.executed_position_error_m)
    assert report.stiffness_error_n_per_m is not None and 0 <= report.stiffness_error_n_per_m <= 2800
    assert report.label_spring_force_n > 0 and np.isfinite(report.spring_force_error_n)
    assert any("spring force" in line for line in report.lines())
    assert any("mm" in line for line in report.lines())
    assert any(line.startswith("distance from the current position: labels ") for line in report.lines())
    assert len(report.axis_fit) == 3 and any(slope is not None and np.isfinite(slope) for slope, _ in report.axis_fit)
    assert any(line.startswith("executed motion vs labelled, per axis") and " z " in line for line in report.lines())
    assert report.gripper_width_error_mm is not None and np.isfinite(report.gripper_width_error_mm)
    # Every synthetic episode squeezes with 5 N: no pair straddles a grasp, and the report says how to find one.
    assert report.grasp_phase_pairs == 0 and report.grasp_force_follow == {}
    assert any(line.startswith("no probed pair straddles the grasp") for line in report.lines())
    # The same probe twice gives the same figures (fixed frames and noise).
    assert probe_policy(acp_checkpoint, "local/labelled", datasets / "labelled", samples=6) == report


def test_probe_policy_measures_which_input_carries_the_grasp_force_across_the_grasp(acp_checkpoint, tmp_path):
    from lerobot_umift.evaluation.probe import GRASP_PHASE_GAP_N, IMAGES, POSE_HISTORY, WRENCH, probe_policy
    from lerobot_umift.labels.dataset import label_dataset
    from lerobot_umift.labels.synthetic import write_dataset

    # Episodes alternate between a light and a firm squeeze: frames of different episodes straddle the grasp.
    write_dataset(tmp_path / "raw", repo_id="local/squeezes", n_episodes=2, n_frames=24, image_size=32, grasp_forces_n=(1.0, 12.0))
    label_dataset("local/squeezes", tmp_path / "raw", "local/squeezes_labelled", tmp_path / "labelled")
    report = probe_policy(acp_checkpoint, "local/squeezes_labelled", tmp_path / "labelled", samples=12)
    assert GRASP_PHASE_GAP_N < 11.0
    assert 0 < report.grasp_phase_pairs < report.samples  # the cross-episode neighbours of the rolled order
    assert set(report.grasp_force_follow) == {IMAGES, POSE_HISTORY, WRENCH}
    assert all(np.isfinite(fraction) for fraction in report.grasp_force_follow.values())
    follow_lines = [line for line in report.lines() if "of the way to its label" in line]
    assert len(follow_lines) == 3 and all(f"({report.grasp_phase_pairs} pairs" in line for line in follow_lines)


def test_probe_policy_reads_a_checkpoint_with_one_observation_step(datasets, tmp_path):
    from lerobot_umift.evaluation.probe import probe_policy

    checkpoint = _train(tmp_path, datasets / "labelled", "local/labelled", n_obs_steps=1)
    report = probe_policy(checkpoint, "local/labelled", datasets / "labelled", samples=4)
    assert report.samples == 4 and np.isfinite(report.executed_position_error_m)


def test_probe_policy_first_frames_draws_only_the_start_of_each_episode(datasets, acp_checkpoint):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from lerobot_umift.evaluation.probe import probe_policy

    episodes = LeRobotDatasetMetadata("local/labelled", root=datasets / "labelled").episodes
    # frame 0 of every episode and nothing else: as many samples as episodes, however many are asked for
    report = probe_policy(acp_checkpoint, "local/labelled", datasets / "labelled", samples=50, first_frames=1)
    assert report.samples == len(episodes) >= 2 and report.first_frames == 1
    assert report.lines()[0].startswith(f"{len(episodes)} frames among the first 1 of each episode;")
    everywhere = probe_policy(acp_checkpoint, "local/labelled", datasets / "labelled", samples=6)
    assert everywhere.first_frames is None and everywhere.samples == 6
    for probed in (report, everywhere):
        assert probed.label_motion_m > 0 and probed.executed_motion_m > 0
    with pytest.raises(ValueError, match="first_frames must be >= 1"):
        probe_policy(acp_checkpoint, "local/labelled", datasets / "labelled", samples=6, first_frames=0)


def test_probe_policy_on_the_wrong_dataset_names_the_command(datasets, acp_checkpoint):
    from lerobot_umift.evaluation.probe import probe_policy

    with pytest.raises(ValueError, match=r"21-D action.*10-D.*umift label"):
        probe_policy(acp_checkpoint, "local/raw", datasets / "raw", samples=4)
    with pytest.raises(FileNotFoundError, match="--root"):
        probe_policy(acp_checkpoint, "local/none", datasets / "nowhere", samples=4)


def test_probe_encoder_reads_the_motion_out_of_every_feature_set(datasets, acp_checkpoint, capsys):
    from lerobot_umift.cli import main
    from lerobot_umift.evaluation.readout import (
        FRESH_DEPTH, FRESH_RGB, PIXELS, TRAINED_DEPTH, TRAINED_DEPTH_RANDOM_CROP, TRAINED_RGB, TRAINED_RGB_RANDOM_CROP,
        encoder_readout,
    )

    report = encoder_readout(acp_checkpoint, "local/labelled", datasets / "labelled", first_frames=4, ahead_steps=3)
    assert report.frames == 4 * report.episodes and report.episodes >= 2
    assert set(report.r2) == {TRAINED_RGB, TRAINED_DEPTH, TRAINED_RGB_RANDOM_CROP, TRAINED_DEPTH_RANDOM_CROP, FRESH_RGB, FRESH_DEPTH, PIXELS}
    assert report.dims[PIXELS] == 24 * 24 and report.dims[TRAINED_RGB] == report.dims[FRESH_RGB]
    assert set(report.spread) == set(report.r2) and report.spread[PIXELS] > 0  # the frames differ
    assert all(np.isfinite(r2).all() and max(r2) <= 1.0 for r2 in report.r2.values())
    assert max(report.motion_std_m) > 0  # the synthetic episodes move
    assert encoder_readout(acp_checkpoint, "local/labelled", datasets / "labelled", first_frames=4, ahead_steps=3) == report
    assert main(["probe-encoder", str(acp_checkpoint), "--repo-id", "local/labelled", "--root", str(datasets / "labelled"),
                 "--first-frames", "4", "--ahead-steps", "3"]) == 0
    printed = capsys.readouterr().out.splitlines()  # after LeRobot's own "Loading weights ..." line
    assert printed[-len(report.lines()):] == report.lines()
    with pytest.raises(ValueError, match="first_frames and ahead_steps must be >= 1"):
        encoder_readout(acp_checkpoint, "local/labelled", datasets / "labelled", ahead_steps=0)


def _meta_only_copy(datasets, tmp_path):
    """What --dataset.streaming=true keeps on disk: the metadata, no data/ tables."""
    import shutil

    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    shutil.copytree(datasets / "labelled" / "meta", tmp_path / "streamed" / "meta")
    return LeRobotDatasetMetadata("local/labelled", root=tmp_path / "streamed")


def test_a_streamed_dataset_fetches_its_tables_for_the_bounds(datasets, tmp_path, monkeypatch):
    import shutil

    import huggingface_hub
    from acp_helpers import tiny_config
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    from lerobot_policy_acp_umift import AcpUmiftPolicy

    full = AcpUmiftPolicy(tiny_config(), dataset_meta=LeRobotDatasetMetadata("local/labelled", root=datasets / "labelled"))
    asked = []

    def hub_with_the_tables(repo_id, repo_type=None, revision=None, allow_patterns=None, **kwargs):
        asked.append((repo_id, repo_type, allow_patterns))
        snapshot = tmp_path / "hub_snapshot"
        shutil.copytree(datasets / "labelled" / "data", snapshot / "data")
        return str(snapshot)

    monkeypatch.setattr(huggingface_hub, "snapshot_download", hub_with_the_tables)
    streamed = AcpUmiftPolicy(tiny_config(), dataset_meta=_meta_only_copy(datasets, tmp_path))
    assert asked == [("local/labelled", "dataset", ["data/*/*.parquet"])]
    for name in ("action_normalizer", "pose_history_normalizer"):
        for bound in ("low", "high"):
            expected = getattr(getattr(full.model, name), bound)
            torch.testing.assert_close(getattr(getattr(streamed.model, name), bound), expected)
    # and they are the dataset's, not the placeholders (a 0.3 m position range)
    assert float(streamed.model.action_normalizer.high[0] - streamed.model.action_normalizer.low[0]) < 0.3


def test_a_streamed_dataset_whose_tables_cannot_be_fetched_names_the_fix(datasets, tmp_path, monkeypatch):
    import huggingface_hub
    from acp_helpers import tiny_config
    from huggingface_hub.errors import LocalEntryNotFoundError

    from lerobot_policy_acp_umift import AcpUmiftPolicy

    def offline_hub(*args, **kwargs):
        raise LocalEntryNotFoundError("HF_HUB_OFFLINE is set")

    monkeypatch.setattr(huggingface_hub, "snapshot_download", offline_hub)
    with pytest.raises(ValueError, match=r"huggingface-cli download --repo-type dataset local/labelled --include 'data/\*/\*.parquet'"):
        AcpUmiftPolicy(tiny_config(), dataset_meta=_meta_only_copy(datasets, tmp_path))
