"""``umift rollout``: how each episode of a checkpoint ended, and the force trace the report plots."""

from __future__ import annotations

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


def test_cli_rolls_each_seed_and_writes_the_first_force_trace(tmp_path, hf_home, tiny_policy_dir, tiny_policy_image, capsys):
    from lerobot_umift.cli import main

    policy_dir = tiny_policy_dir
    out = tmp_path / "eval"
    args = ["rollout", str(policy_dir), "--episodes", "2", "--seed", "7", "--max-steps", "2",
            "--image-size", str(tiny_policy_image), "--forces-out", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out.splitlines()
    printed = printed[next(i for i, line in enumerate(printed) if line.startswith("seed ")):]  # after LeRobot's loading message
    # Two policy steps cannot wipe the board: both episodes run out of steps, each on its own seed.
    assert printed[:3] == ["seed 7: step_limit after 2 steps", "seed 8: step_limit after 2 steps", "0/2 success; step_limit 2"]
    trace = ForceTrace.load(out / "forces.npz")
    assert trace.steps == 2 and trace.outcome == "step_limit" and trace.seed == 7 and len(trace.time_s) == 2
    assert trace.time_s[1] > trace.time_s[0]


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
