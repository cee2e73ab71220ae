"""Why a policy lets go of a held object in a rollout: which input, at that re-plan, makes it let go?

A rollout (:func:`~lerobot_umift.evaluation.rollout.rollout_episodes` with ``keep_plans``) keeps the
observation stack of every re-plan. The *release plan* is the first whose executed grasp force falls
below ``RELEASED_BELOW_N`` after an earlier plan held above ``HELD_ABOVE_N`` (:func:`first_release`).
There and at the plan before it, the policy plans again ``draws`` times, with fixed noise draws, as
observed and with one input group (the images, the wrench window or the pose history) taken from the
other plan (:func:`swapped`). If the release plan holds on once it reads the earlier plan's images,
and the earlier plan lets go once it reads the release plan's images, the images made it let go.

``umift probe-release CHECKPOINT --task ... --scenario ... --seed S`` prints the cases.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_umift import features as F
from lerobot_umift.evaluation.probe import IMAGES, POSE_HISTORY, WRENCH, reanchored_history
from lerobot_umift.evaluation.rollout import Plan, add_policy_in_sim_arguments, check_policy_and_scene

HELD_ABOVE_N = 10.0  # a plan commanding more than this holds the object
RELEASED_BELOW_N = 5.0  # a later plan commanding less than this lets it go
GRASP_FORCE_INDEX = F.ACP_ACTION_SLICES["grasp_force_n"].start
WIDTH_INDEX = F.ACP_ACTION_SLICES["gripper_width_m"].start
INPUT_GROUPS = (IMAGES, WRENCH, POSE_HISTORY)


def first_release(grasp_forces_n: Sequence[float], held_above_n: float = HELD_ABOVE_N,
                  released_below_n: float = RELEASED_BELOW_N) -> int | None:
    """Index of the first plan commanding less than ``released_below_n`` after one that commanded more than
    ``held_above_n``; None when the policy never lets go of a held object."""
    if released_below_n >= held_above_n:
        raise ValueError(f"released_below_n ({released_below_n}) must be below held_above_n ({held_above_n})")
    held = False
    for index, force in enumerate(grasp_forces_n):
        if held and force < released_below_n:
            return index
        held = held or force > held_above_n
    return None


def swapped(observation: dict, other: dict, group: str) -> dict:
    """``observation`` with one input group taken from ``other`` (both stacks of one re-plan, batch 1).

    The pose history is taken as motion: ``other``'s past poses relative to its current pose, re-anchored
    at ``observation``'s current pose (so the current pose, which places the relative action, stays).
    """
    if group == IMAGES:
        return {**observation, **{key: other[key] for key in (F.RGB_KEY, F.DEPTH_KEY) if key in other}}
    if group == WRENCH:
        if F.WRENCH_WINDOW_KEY not in observation:
            raise ValueError("this policy reads no wrench window (variant dp): there is none to swap")
        return {**observation, F.WRENCH_WINDOW_KEY: other[F.WRENCH_WINDOW_KEY]}
    if group == POSE_HISTORY:
        import torch

        both = torch.cat([observation["observation.state"], other["observation.state"]])
        return {**observation, "observation.state": reanchored_history(both, torch.tensor([1, 0]))[:1]}
    raise ValueError(f"unknown input group {group!r}; one of {INPUT_GROUPS}")


@dataclass(frozen=True)
class Replans:
    """What ``draws`` re-plans of one observation stack executed first."""

    draws: int
    released: int  # draws whose grasp force is below RELEASED_BELOW_N
    grasp_force_n: float  # mean over the draws
    width_mm: float  # mean over the draws


def replan(policy, postprocessor, observation: dict, draws: int, seed: int = 0) -> Replans:
    """Plan ``draws`` times from ``observation`` with the noise draws of ``seed`` (the same for every case)."""
    import torch

    config = policy.config
    generator = torch.Generator().manual_seed(seed)
    firsts = []
    with torch.inference_mode():
        for _ in range(draws):
            noise = torch.randn(1, config.horizon, len(config.model_action_names), generator=generator)
            firsts.append(postprocessor(policy.acting_model.generate_actions(observation, noise=noise)[:, 0])[0].cpu().numpy())
    firsts = np.asarray(firsts)
    grasp = firsts[:, GRASP_FORCE_INDEX]
    return Replans(draws, int((grasp < RELEASED_BELOW_N).sum()), float(grasp.mean()), float(1e3 * firsts[:, WIDTH_INDEX].mean()))


@dataclass(frozen=True)
class ReleaseReport:
    """One rollout's re-plans and, where the policy let go of a held object, the counterfactual re-plans there."""

    seed: int
    outcome: str
    plan_steps: tuple[int, ...]
    plan_grasp_forces_n: tuple[float, ...]
    release_step: int | None = None
    before_step: int | None = None
    cases: dict[str, Replans] | None = None  # case description -> its re-plans

    def lines(self) -> list[str]:
        """Human-readable summary."""
        plans = " ".join(f"{step}:{force:.1f}" for step, force in zip(self.plan_steps, self.plan_grasp_forces_n, strict=True))
        out = [f"seed {self.seed}: {self.outcome}", f"grasp force commanded at each re-plan (step:N): {plans}"]
        if self.release_step is None:
            out.append(f"the policy never let go of a held object (no plan below {RELEASED_BELOW_N:.0f} N after one above "
                       f"{HELD_ABOVE_N:.0f} N)")
            return out
        out.append(f"it let go at the re-plan of step {self.release_step}; the plan before was at step {self.before_step}")
        width = max(len(name) for name in self.cases)
        for name, result in self.cases.items():
            out.append(f"  {name:<{width}}  lets go in {result.released:>2}/{result.draws} draws, grasp force "
                       f"{result.grasp_force_n:5.1f} N, width {result.width_mm:5.1f} mm")
        return out


def counterfactual_cases(policy, postprocessor, before: Plan, release: Plan, draws: int, seed: int = 0) -> dict[str, Replans]:
    """Both plans as observed, then each with one input group taken from the other."""
    groups = [group for group in INPUT_GROUPS if group != WRENCH or F.WRENCH_WINDOW_KEY in release.observation]
    cases = {
        f"step {before.step} (before), as observed": before.observation,
        f"step {release.step} (release), as observed": release.observation,
    }
    for group in groups:
        cases[f"step {release.step} with the {group} of step {before.step}"] = swapped(release.observation, before.observation, group)
    for group in groups:
        cases[f"step {before.step} with the {group} of step {release.step}"] = swapped(before.observation, release.observation, group)
    return {name: replan(policy, postprocessor, observation, draws, seed) for name, observation in cases.items()}


def probe_release(checkpoint: str | Path, task: str, scenario: str | None, seed: int, draws: int = 32,
                  image_size: int | None = None, device: str = "cpu", max_steps: int | None = None) -> ReleaseReport:
    """Roll ``checkpoint`` on ``seed`` (as ``umift rollout`` does) and probe the first release of a held object."""
    from lerobot_umift.evaluation.rollout import load_policy, rollout_episodes

    if draws < 1:
        raise ValueError(f"draws must be at least 1, got {draws}")
    (trace,) = rollout_episodes(checkpoint, task, scenario, [seed], image_size, device, max_steps, keep_plans=True)
    if not trace.plans:
        raise ValueError(f"{checkpoint} exposes no re-plans (last_plan_observation): probe-release reads acp_umift policies")
    forces = tuple(float(plan.action[GRASP_FORCE_INDEX]) for plan in trace.plans)
    report = ReleaseReport(seed, trace.outcome + (f" ({trace.detail})" if trace.detail else "") + f" after {trace.steps} steps",
                           tuple(plan.step for plan in trace.plans), forces)
    index = first_release(forces)
    if index is None:
        return report
    policy, _, postprocessor = load_policy(checkpoint, device)
    before, release = trace.plans[index - 1], trace.plans[index]
    cases = counterfactual_cases(policy, postprocessor, before, release, draws)
    return ReleaseReport(report.seed, report.outcome, report.plan_steps, forces, release.step, before.step, cases)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``umift probe-release``."""
    check_policy_and_scene(args.checkpoint, args.task, args.scenario)
    report = probe_release(args.checkpoint, args.task, args.scenario, args.seed, args.draws, args.image_size, args.device,
                           args.max_steps)
    print("\n".join(report.lines()))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift probe-release``."""
    parser = subparsers.add_parser("probe-release", help="which input makes a policy let go of a held object in a rollout")
    add_policy_in_sim_arguments(parser)
    parser.add_argument("--scenario", default=None, help="a test scenario of the task (SPEC 7)")
    parser.add_argument("--seed", type=int, default=0, help="the env seed (lerobot-eval's --seed gives the same scene)")
    parser.add_argument("--draws", type=int, default=32, help="noise draws per counterfactual re-plan")
    parser.set_defaults(func=run)
