"""``umift probe-release``: at the re-plan where a policy lets go of a held object, which input made it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_umift import features as F
from lerobot_umift.evaluation.probe import IMAGES, POSE_HISTORY, WRENCH
from lerobot_umift.evaluation.release import (
    GRASP_FORCE_INDEX,
    WIDTH_INDEX,
    ReleaseReport,
    Replans,
    first_release,
    replan,
    swapped,
)


def test_the_release_is_the_first_light_plan_after_a_firm_one():
    assert first_release([0.0, 0.5, 8.0, 14.0, 15.0, 9.0, 1.8, 0.0]) == 6  # 9 N is not yet a release
    assert first_release([0.0, 1.0, 4.0, 0.0]) is None  # never held: the approach's light plans do not count
    assert first_release([12.0, 16.0, 15.0]) is None  # held to the end
    with pytest.raises(ValueError, match="must be below held_above_n"):
        first_release([1.0], held_above_n=5.0, released_below_n=5.0)


def test_the_report_lists_every_plan_and_each_counterfactual():
    quiet = ReleaseReport(3, "success after 90 steps", (1, 5), (0.0, 15.0))
    assert quiet.lines()[1] == "grasp force commanded at each re-plan (step:N): 1:0.0 5:15.0"
    assert quiet.lines()[2].startswith("the policy never let go of a held object")
    cases = {"step 41 (before), as observed": Replans(32, 0, 15.0, 49.6), "step 45 (release), as observed": Replans(32, 32, 1.9, 76.6)}
    let_go = ReleaseReport(3, "safety_stop after 52 steps", (41, 45), (14.8, 1.8), 45, 41, cases)
    lines = let_go.lines()
    assert lines[2] == "it let go at the re-plan of step 45; the plan before was at step 41"
    assert lines[4].strip() == "step 45 (release), as observed  lets go in 32/32 draws, grasp force   1.9 N, width  76.6 mm"


@pytest.fixture()
def two_plans(tiny_policy_dir):
    """The first two re-plans of a real rollout of the tiny policy in the wiping sim."""
    from lerobot_umift.evaluation.rollout import load_policy, rollout_episodes

    (trace,) = rollout_episodes(tiny_policy_dir, "WhiteboardWipe-v0", "normal", [5], max_steps=8, keep_plans=True)
    policy, _, postprocessor = load_policy(tiny_policy_dir)
    return policy, postprocessor, trace


def test_a_rollout_keeps_each_re_plan_with_the_action_it_executed(two_plans):
    policy, postprocessor, trace = two_plans
    # n_action_steps 4: plans at steps 1 and 5; each read two observation steps.
    assert [plan.step for plan in trace.plans] == [1, 5]
    first, second = trace.plans
    assert first.observation["observation.state"].shape[:2] == (1, policy.config.n_obs_steps)
    assert not torch.equal(first.observation[F.RGB_KEY], second.observation[F.RGB_KEY])
    assert first.action.shape == (F.ACP_ACTION_DIM,) and np.isfinite(first.action).all()


def test_taking_every_input_from_the_other_plan_gives_its_grasp_and_width(two_plans):
    policy, postprocessor, trace = two_plans
    before, release = trace.plans
    mixed = release.observation
    for group in (IMAGES, WRENCH, POSE_HISTORY):
        mixed = swapped(mixed, before.observation, group)
    # The current pose stays the release plan's (it only places the relative motion); grasp and width follow the inputs.
    torch.testing.assert_close(mixed["observation.state"][:, -1, :9], release.observation["observation.state"][:, -1, :9])
    other, own, everything = (replan(policy, postprocessor, obs, draws=3) for obs in (before.observation, release.observation, mixed))
    assert everything.grasp_force_n == pytest.approx(other.grasp_force_n, abs=1e-4)
    assert everything.width_mm == pytest.approx(other.width_mm, abs=1e-4)
    assert own.grasp_force_n != pytest.approx(other.grasp_force_n, abs=1e-4)  # the two plans differ, so the test can fail
    assert replan(policy, postprocessor, release.observation, draws=3) == own  # fixed noise draws: repeatable
    with pytest.raises(ValueError, match="unknown input group"):
        swapped(release.observation, before.observation, "audio")
    assert GRASP_FORCE_INDEX == 20 and WIDTH_INDEX == 19


def test_cli_rolls_the_seed_and_says_when_the_policy_never_let_go(tiny_policy_dir, capsys):
    from lerobot_umift.cli import main

    assert main(["probe-release", str(tiny_policy_dir), "--scenario", "normal", "--seed", "5", "--max-steps", "8"]) == 0
    printed = capsys.readouterr().out.splitlines()
    start = next(i for i, line in enumerate(printed) if line.startswith("seed 5: "))
    assert printed[start] == "seed 5: step_limit after 8 steps"
    assert printed[start + 1].startswith("grasp force commanded at each re-plan (step:N): 1:")
    assert printed[start + 2].startswith("the policy never let go")
    with pytest.raises(SystemExit, match="unknown scenario 'nope'"):
        main(["probe-release", str(tiny_policy_dir), "--scenario", "nope"])
