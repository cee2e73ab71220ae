"""``umift probe-release``: at the re-plan where a policy lets go of a held object (or goes soft holding it), which input
made it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_umift import features as F
from lerobot_umift.evaluation.probe import IMAGES, POSE_HISTORY, WRENCH
from lerobot_umift.evaluation.release import (
    GRASP_FORCE_INDEX,
    SOFTEN,
    STIFFNESS_INDEX,
    WIDTH_INDEX,
    EventReport,
    Replans,
    first_release,
    first_softening,
    replan,
    swapped,
)


def test_the_release_is_the_first_light_plan_after_a_firm_one():
    assert first_release([0.0, 0.5, 8.0, 14.0, 15.0, 9.0, 1.8, 0.0]) == 6  # 9 N is not yet a release
    assert first_release([0.0, 1.0, 4.0, 0.0]) is None  # never held: the approach's light plans do not count
    assert first_release([12.0, 16.0, 15.0]) is None  # held to the end
    with pytest.raises(ValueError, match="must be below held_above_n"):
        first_release([1.0], held_above_n=5.0, released_below_n=5.0)


def test_going_soft_counts_only_from_a_stiff_plan_while_holding():
    forces = [0.0, 9.0, 17.0, 18.0, 18.0, 16.0]
    assert first_softening([3000, 2950, 200, 200, 3000, 400], forces) == 2  # soft as it starts to hold: the pressing mode
    assert first_softening([3000, 400, 200, 200, 200, 200], forces) is None  # already soft before it held: no switch
    assert first_softening([3000, 3000, 3000, 3000, 2900, 600], forces) == 5
    assert first_softening([3000, 200, 3000, 200], [0.0, 2.0, 1.0, 3.0]) is None  # soft on the approach, never holding
    with pytest.raises(ValueError, match="one stiffness per grasp force"):
        first_softening([3000.0], [1.0, 2.0])


def test_the_report_lists_every_plan_and_each_counterfactual():
    quiet = EventReport(3, "success after 90 steps", (1, 5), (0.0, 15.0))
    assert quiet.lines()[1] == "grasp force commanded at each re-plan (step:N): 1:0.0 5:15.0"
    assert quiet.lines()[2].startswith("the policy never let go of a held object")
    cases = {"step 41 (before), as observed": Replans(32, 0, 15.0, 49.6, 0, 3000.0, 0.0),
             "step 45 (release), as observed": Replans(32, 32, 1.9, 76.6, 0, 2990.0, 0.4)}
    let_go = EventReport(3, "safety_stop after 52 steps", (41, 45), (14.8, 1.8), event_step=45, before_step=41, cases=cases)
    lines = let_go.lines()
    assert lines[2] == "it let go at the re-plan of step 45; the plan before was at step 41"
    assert lines[4].strip() == "step 45 (release), as observed  lets go in 32/32 draws, grasp force   1.9 N, width  76.6 mm"


def test_the_soften_report_shows_stiffness_and_spring_force():
    soft = {"step 37 (soften), as observed": Replans(16, 0, 17.2, 49.5, 16, 200.0, 12.4)}
    report = EventReport(7, "safety_stop after 43 steps", (33, 37), (9.0, 17.0), SOFTEN, (2950.0, 200.0), 37, 33, soft)
    lines = report.lines()
    assert lines[1] == "stiffness and grasp force commanded at each re-plan (step:N/m:N): 33:2950:9.0 37:200:17.0"
    assert lines[2] == "it went soft at the re-plan of step 37; the plan before was at step 33"
    assert lines[3].strip() == ("step 37 (soften), as observed  goes soft in 16/16 draws, stiffness    200 N/m, "
                                "spring force  12.4 N, grasp force  17.2 N")
    never = EventReport(7, "success after 90 steps", (33, 37), (9.0, 17.0), SOFTEN, (2950.0, 2990.0))
    assert never.lines()[2].startswith("the policy never went soft (below 1000 N/m")
    with pytest.raises(ValueError, match="needs plan_stiffnesses_n_per_m"):
        EventReport(7, "success", (1,), (0.0,), SOFTEN)
    with pytest.raises(ValueError, match="unknown event 'slip'"):
        EventReport(7, "success", (1,), (0.0,), "slip")


@pytest.fixture()
def two_plans(tiny_policy_dir):
    """The first two re-plans of a real rollout of the tiny policy in the wiping sim."""
    from lerobot_umift.evaluation.rollout import load_policy, rollout_episodes

    loaded = load_policy(tiny_policy_dir)
    (trace,) = rollout_episodes(tiny_policy_dir, "WhiteboardWipe-v0", "normal", [5], max_steps=8, keep_plans=True, loaded=loaded)
    policy, _, postprocessor = loaded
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
    assert everything.stiffness_n_per_m == pytest.approx(other.stiffness_n_per_m, rel=1e-5)
    assert everything.spring_force_n == pytest.approx(other.spring_force_n, rel=1e-4, abs=1e-4)
    assert own.grasp_force_n != pytest.approx(other.grasp_force_n, abs=1e-4)  # the two plans differ, so the test can fail
    assert replan(policy, postprocessor, release.observation, draws=3) == own  # fixed noise draws: repeatable
    with pytest.raises(ValueError, match="unknown input group"):
        swapped(release.observation, before.observation, "audio")
    assert GRASP_FORCE_INDEX == 20 and WIDTH_INDEX == 19 and STIFFNESS_INDEX == 18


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


def test_cli_soften_prints_each_plans_stiffness_and_refuses_a_policy_without_compliance(tiny_policy_dir, tmp_path, capsys):
    import json
    import shutil

    from lerobot_umift.cli import main

    assert main(["probe-release", str(tiny_policy_dir), "--scenario", "normal", "--seed", "5", "--max-steps", "8",
                 "--event", "soften", "--draws", "2"]) == 0
    printed = capsys.readouterr().out.splitlines()
    start = next(i for i, line in enumerate(printed) if line.startswith("seed 5: "))
    assert printed[start + 1].startswith("stiffness and grasp force commanded at each re-plan (step:N/m:N): 1:")
    assert printed[start + 2].startswith(("the policy never went soft", "it went soft at the re-plan of step 5"))
    stiff = tmp_path / "dp_force"
    shutil.copytree(tiny_policy_dir, stiff)
    config = json.loads((stiff / "config.json").read_text())
    (stiff / "config.json").write_text(json.dumps({**config, "variant": "dp_force"}))
    with pytest.raises(SystemExit, match="'dp_force' variant, which commands no stiffness.*use --event release"):
        main(["probe-release", str(stiff), "--scenario", "normal", "--event", "soften"])
