"""``umift rollout``: how each episode of a checkpoint ended, and the force trace the report plots."""

from __future__ import annotations

import re

import pytest

from lerobot_umift.evaluation.rollout import (
    ForceTrace,
    episode_outcome,
    outcome_summary,
)


def test_outcome_names_success_then_the_failure_then_the_step_limit():
    assert episode_outcome({"is_success": True, "failure": ""}, ended=True) == "success"
    assert episode_outcome({"is_success": False, "failure": "safety_stop", "safety_event": "left CoinFT fz"}, ended=True) == "safety_stop"
    assert episode_outcome({"is_success": False, "failure": "too_many_wipes"}, ended=True) == "too_many_wipes"
    assert episode_outcome({"is_success": False, "failure": ""}, ended=False) == "step_limit"
    assert episode_outcome({"is_success": False, "failure": ""}, ended=True) == "failed"


def _trace(outcome: str) -> ForceTrace:
    import numpy as np

    return ForceTrace(np.zeros(2), np.zeros(2), np.zeros(2), outcome == "success", 2, outcome)


def test_summary_counts_successes_then_the_other_outcomes_most_common_first():
    traces = [_trace(name) for name in ("safety_stop", "success", "too_many_wipes", "safety_stop", "success")]
    assert outcome_summary(traces) == "2/5 success; safety_stop 2, too_many_wipes 1"
    assert outcome_summary([_trace("success")]) == "1/1 success"


def test_cli_rolls_each_seed_and_writes_the_first_force_trace(tmp_path, hf_home, tiny_policy_dir, capsys):
    from lerobot_umift.cli import main

    policy_dir = tiny_policy_dir
    out = tmp_path / "eval"
    # no --image-size: the cameras take the size of the policy's training images
    args = ["rollout", str(policy_dir), "--episodes", "2", "--seed", "7", "--max-steps", "2",
            "--forces-out", str(out), "--steps-out", str(out / "steps")]
    assert main(args) == 0
    printed = capsys.readouterr().out.splitlines()
    printed = printed[next(i for i, line in enumerate(printed) if line.startswith("seed ")):]  # after LeRobot's loading message
    # Two policy steps cannot wipe the board: both episodes run out of steps, each on its own seed, with the
    # task's line on how far each got (all the ink left, no wipe yet).
    progress = r"; ([\d.]+) cm\^2 of ink left after 0 wipes \(success: under 1 within 5\); pressed at most [\d.]+ N"
    for seed, line in zip((7, 8), printed[:2], strict=True):
        match = re.fullmatch(rf"seed {seed}: step_limit after 2 steps{progress}", line)
        assert match and float(match[1]) > 1.0, line
    assert printed[2] == "0/2 success; step_limit 2"
    trace = ForceTrace.load(out / "forces.npz")
    assert trace.steps == 2 and trace.outcome == "step_limit" and trace.seed == 7 and len(trace.time_s) == 2
    assert trace.time_s[1] > trace.time_s[0]
    # One CSV per episode, a row per step, the task's info beside the commands and the finger forces.
    import csv

    for seed in (7, 8):
        rows = list(csv.DictReader((out / "steps" / f"steps_seed{seed}.csv").open()))
        assert [int(row["step"]) for row in rows] == [1, 2]
        assert float(rows[1]["time_s"]) > float(rows[0]["time_s"])
        assert {"cmd_stiffness_n_per_m", "cmd_grasp_force_n", "left_fz_n", "info_remaining_ink_cm2"} <= set(rows[0])
        assert float(rows[0]["info_remaining_ink_cm2"]) > 1.0  # nothing wiped yet
    assert float(rows[0]["time_s"]) == pytest.approx(trace.time_s[0])  # the same clock as forces.npz


def test_the_camera_size_is_read_from_the_policy_s_training_images(tiny_policy_dir, tiny_policy_image):
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_umift.evaluation.rollout import trained_image_size

    config = PreTrainedConfig.from_pretrained(tiny_policy_dir)
    assert tiny_policy_image != 96  # the old fixed default would not pass for it
    assert trained_image_size(config) == tiny_policy_image
    config.input_features["observation.images.rgb"] = PolicyFeature(type=FeatureType.VISUAL, shape=(3, 48, 64))
    with pytest.raises(ValueError, match=r"48x64 images; the sim cameras are square: pass the camera size \(--image-size\)"):
        trained_image_size(config)


def test_step_row_reads_the_commands_from_the_action_and_the_forces_from_the_state():
    import numpy as np

    from lerobot_umift.control.fingers import FingerGeometry
    from lerobot_umift.evaluation.step_log import step_row, write_step_log

    geometry = FingerGeometry()
    state = np.zeros(22)
    state[:3], state[9] = (0.1, 0.2, 0.3), 0.04
    state[12] = state[18] = -12.0  # both fingers squeezing at 12 N (CoinFT z points at the object)
    action = np.zeros(21)
    action[2], action[11] = 0.30, 0.27  # virtual target 3 cm below the reference
    action[18], action[19], action[20] = 800.0, 0.035, 15.0
    info = {"is_success": False, "remaining_ink_cm2": 42.5, "failure": "", "lit": True, "pins": np.zeros(2)}
    row = step_row(3, 1.25, state, action, info, geometry)
    assert row["step"] == 3 and row["tcp_z_m"] == pytest.approx(0.3) and row["gripper_width_m"] == pytest.approx(0.04)
    assert row["cmd_stiffness_n_per_m"] == 800.0 and row["cmd_spring_offset_m"] == pytest.approx(0.03)
    assert row["cmd_gripper_width_m"] == pytest.approx(0.035) and row["cmd_grasp_force_n"] == 15.0
    assert row["grasp_force_n"] == pytest.approx(12.0) and row["left_fz_n"] == -12.0
    assert row["contact_force_n"] == pytest.approx(0.0, abs=1e-9)  # a pure squeeze cancels at the TCP
    # Scalars and flags of the task's info are kept; strings and arrays are not.
    assert row["info_remaining_ink_cm2"] == 42.5 and row["info_lit"] == 1.0 and row["info_is_success"] == 0.0
    assert "info_failure" not in row and "info_pins" not in row
    with pytest.raises(ValueError, match="at least one step"):
        write_step_log([], "unused.csv")


def test_cli_refuses_a_folder_that_is_not_a_policy_and_unknown_names(tmp_path, tiny_policy_dir):
    from lerobot_umift.cli import main

    with pytest.raises(SystemExit, match="unknown scenario 'nope' for WhiteboardWipe-v0; valid scenarios: normal"):
        main(["rollout", str(tiny_policy_dir), "--scenario", "nope"])
    with pytest.raises(SystemExit, match="unknown task 'Foo-v0'; valid tasks: BulbInsertion-v0"):
        main(["rollout", str(tiny_policy_dir), "--task", "Foo-v0"])

    with pytest.raises(SystemExit, match="pretrained_model"):
        main(["rollout", str(tmp_path)])
    with pytest.raises(SystemExit, match="--episodes must be at least 1"):
        main(["rollout", str(tmp_path), "--episodes", "0"])
    for flag in ("--max-steps", "--image-size"):  # 0 was read as "not given"
        with pytest.raises(SystemExit, match=f"{flag} must be at least 1, got 0"):
            main(["rollout", str(tiny_policy_dir), flag, "0"])
    unfinished = tmp_path / "unfinished"
    unfinished.mkdir()
    (unfinished / "config.json").write_text((tiny_policy_dir / "config.json").read_text())
    with pytest.raises(SystemExit, match="no model.safetensors"):
        main(["rollout", str(unfinished)])


def test_cli_refuses_a_force_trace_folder_of_another_run(tmp_path, tiny_policy_dir):
    """The tiny policy is an ACP: its trace must not land in DP's eval folder, nor another scenario's."""
    from lerobot_umift.cli import main

    for laid_out_as in ("WhiteboardWipe-v0/dp/normal", "WhiteboardWipe-v0/acp/board_height", "SkewerZucchini-v0/acp/normal"):
        with pytest.raises(SystemExit, match=f"is the eval folder of {laid_out_as} .* the acp checkpoint on WhiteboardWipe-v0/normal"):
            main(["rollout", str(tiny_policy_dir), "--forces-out", str(tmp_path / "eval" / laid_out_as)])


def test_a_rollout_in_another_scene_sees_other_surroundings_of_the_same_scene(tiny_policy_dir):
    """``scene`` (``umift rollout --scene``) changes what the cameras see, not where things are."""
    import torch

    from lerobot_umift import features as F
    from lerobot_umift.evaluation.rollout import load_policy, rollout_episodes

    loaded = load_policy(tiny_policy_dir)
    first_plans = {}
    for scene in ("lab", "wild_test"):
        (trace,) = rollout_episodes(tiny_policy_dir, "SkewerZucchini-v0", "normal", [3], max_steps=1, keep_plans=True,
                                    loaded=loaded, scene=scene)
        first_plans[scene] = trace.plans[0].observation
    lab, wild = first_plans["lab"], first_plans["wild_test"]
    torch.testing.assert_close(lab["observation.state"], wild["observation.state"])  # the same robot and scene
    assert (lab[F.RGB_KEY] - wild[F.RGB_KEY]).abs().mean() > 0.02  # in other surroundings


def test_cli_refuses_an_unknown_scene_before_the_policy_loads(tmp_path, tiny_policy_dir):
    from lerobot_umift.cli import main

    with pytest.raises(SystemExit, match=r"unknown scene 'wild_99'; valid scenes: lab, wild_00 .. wild_14 \(training\), "
                                         r"wild_test \(held out\) \(--scene\)"):
        main(["rollout", str(tiny_policy_dir), "--scene", "wild_99"])
    with pytest.raises(SystemExit, match=r"unknown scene 'garden'; valid scenes: .* \(--scene\)"):
        main(["probe-release", str(tiny_policy_dir), "--scene", "garden"])
