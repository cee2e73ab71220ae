"""Why a policy lets go of a held object in a rollout, or goes compliant while holding it: which input does it?

A rollout (:func:`~lerobot_umift.evaluation.rollout.rollout_episodes` with ``keep_plans``) keeps the
observation stack of every re-plan. Two events are probed:

- ``release``: the first plan whose executed grasp force falls below ``RELEASED_BELOW_N`` after an earlier
  plan held above ``HELD_ABOVE_N`` (:func:`first_release`);
- ``soften``: the first plan commanding a stiffness below ``SOFT_BELOW_N_PER_M`` right after a stiffer one,
  while it holds the object above ``HELD_ABOVE_N`` (:func:`first_softening`): where an ACP switches from
  carrying to pressing.

There and at the plan before it, the policy plans again ``draws`` times, with fixed noise draws, as
observed and with one input group (the images, the wrench window or the pose history) taken from the
other plan (:func:`swapped`). If the release plan holds on once it reads the earlier plan's images,
and the earlier plan lets go once it reads the release plan's images, the images made it let go.

``umift probe-release CHECKPOINT --task ... --scenario ... --seed S [--event soften]`` prints the cases.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_umift import features as F
from lerobot_umift.evaluation.probe import IMAGES, POSE_HISTORY, WRENCH, reanchored_history
from lerobot_umift.evaluation.rollout import Plan, add_policy_in_sim_arguments, check_policy_and_scene

HELD_ABOVE_N = 10.0  # a plan commanding more than this holds the object
RELEASED_BELOW_N = 5.0  # a later plan commanding less than this lets it go
SOFT_BELOW_N_PER_M = 1000.0  # a plan commanding less than this is compliant (SPEC 5's k range: 200-3000 N/m)
GRASP_FORCE_INDEX = F.ACP_ACTION_SLICES["grasp_force_n"].start
WIDTH_INDEX = F.ACP_ACTION_SLICES["gripper_width_m"].start
STIFFNESS_INDEX = F.ACP_ACTION_SLICES["stiffness"].start
INPUT_GROUPS = (IMAGES, WRENCH, POSE_HISTORY)
RELEASE, SOFTEN = "release", "soften"
EVENTS = (RELEASE, SOFTEN)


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


def first_softening(stiffnesses_n_per_m: Sequence[float], grasp_forces_n: Sequence[float],
                    soft_below_n_per_m: float = SOFT_BELOW_N_PER_M, held_above_n: float = HELD_ABOVE_N) -> int | None:
    """Index of the first plan commanding a stiffness below ``soft_below_n_per_m`` while the plan before did not,
    with its grasp force above ``held_above_n`` (it holds the object); None when the policy never goes soft so."""
    if len(stiffnesses_n_per_m) != len(grasp_forces_n):
        raise ValueError(f"one stiffness per grasp force: got {len(stiffnesses_n_per_m)} and {len(grasp_forces_n)}")
    for index in range(1, len(stiffnesses_n_per_m)):
        if (grasp_forces_n[index] > held_above_n and stiffnesses_n_per_m[index] < soft_below_n_per_m
                <= stiffnesses_n_per_m[index - 1]):
            return index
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
    softened: int  # draws whose stiffness is below SOFT_BELOW_N_PER_M
    stiffness_n_per_m: float  # mean over the draws
    spring_force_n: float  # mean over the draws of |k (p_virtual - p_reference)|: what it would press with

    def line(self, event: str) -> str:
        """The draws' outcome for ``event`` and the mean commands that decide it."""
        if event == SOFTEN:
            return (f"goes soft in {self.softened:>2}/{self.draws} draws, stiffness {self.stiffness_n_per_m:6.0f} N/m, "
                    f"spring force {self.spring_force_n:5.1f} N, grasp force {self.grasp_force_n:5.1f} N")
        return (f"lets go in {self.released:>2}/{self.draws} draws, grasp force {self.grasp_force_n:5.1f} N, "
                f"width {self.width_mm:5.1f} mm")


def replan(policy, postprocessor, observation: dict, draws: int, seed: int = 0) -> Replans:
    """Plan ``draws`` times from ``observation`` with the noise draws of ``seed`` (the same for every case)."""
    import torch
    from lerobot_policy_acp_umift.pose_ops import spring_force_n

    config = policy.config
    generator = torch.Generator().manual_seed(seed)
    firsts = []
    with torch.inference_mode():
        for _ in range(draws):
            noise = torch.randn(1, config.horizon, len(config.model_action_names), generator=generator)
            firsts.append(postprocessor(policy.acting_model.generate_actions(observation, noise=noise)[:, 0])[0].cpu().numpy())
    firsts = np.asarray(firsts)
    grasp, stiffness = firsts[:, GRASP_FORCE_INDEX], firsts[:, STIFFNESS_INDEX]
    spring = np.linalg.norm(spring_force_n(torch.from_numpy(firsts)).numpy(), axis=-1)
    return Replans(draws, int((grasp < RELEASED_BELOW_N).sum()), float(grasp.mean()), float(1e3 * firsts[:, WIDTH_INDEX].mean()),
                   int((stiffness < SOFT_BELOW_N_PER_M).sum()), float(stiffness.mean()), float(spring.mean()))


@dataclass(frozen=True)
class EventReport:
    """One rollout's re-plans and, where the event happened, the counterfactual re-plans there.

    ``plan_stiffnesses_n_per_m`` is given for the ``soften`` event (it is printed beside each plan's grasp force).
    """

    seed: int
    outcome: str
    plan_steps: tuple[int, ...]
    plan_grasp_forces_n: tuple[float, ...]
    event: str = RELEASE
    plan_stiffnesses_n_per_m: tuple[float, ...] | None = None
    event_step: int | None = None
    before_step: int | None = None
    cases: dict[str, Replans] | None = None  # case description -> its re-plans

    def __post_init__(self) -> None:
        if self.event not in EVENTS:
            raise ValueError(f"unknown event {self.event!r}; one of {EVENTS}")
        if self.event == SOFTEN and self.plan_stiffnesses_n_per_m is None:
            raise ValueError("the soften event needs plan_stiffnesses_n_per_m (each plan's commanded stiffness)")

    def lines(self) -> list[str]:
        """Human-readable summary."""
        out = [f"seed {self.seed}: {self.outcome}"]
        if self.event == SOFTEN:
            plans = " ".join(f"{step}:{k:.0f}:{force:.1f}" for step, k, force in
                             zip(self.plan_steps, self.plan_stiffnesses_n_per_m, self.plan_grasp_forces_n, strict=True))
            out.append(f"stiffness and grasp force commanded at each re-plan (step:N/m:N): {plans}")
        else:
            plans = " ".join(f"{step}:{force:.1f}" for step, force in zip(self.plan_steps, self.plan_grasp_forces_n, strict=True))
            out.append(f"grasp force commanded at each re-plan (step:N): {plans}")
        if self.event_step is None:
            if self.event == SOFTEN:
                out.append(f"the policy never went soft (below {SOFT_BELOW_N_PER_M:.0f} N/m after a stiffer plan) while "
                           f"holding the object (grasp force above {HELD_ABOVE_N:.0f} N)")
            else:
                out.append(f"the policy never let go of a held object (no plan below {RELEASED_BELOW_N:.0f} N after one "
                           f"above {HELD_ABOVE_N:.0f} N)")
            return out
        verb = "went soft" if self.event == SOFTEN else "let go"
        out.append(f"it {verb} at the re-plan of step {self.event_step}; the plan before was at step {self.before_step}")
        width = max(len(name) for name in self.cases)
        for name, result in self.cases.items():
            out.append(f"  {name:<{width}}  {result.line(self.event)}")
        return out


def counterfactual_cases(policy, postprocessor, before: Plan, at_event: Plan, draws: int, seed: int = 0,
                         event: str = RELEASE) -> dict[str, Replans]:
    """Both plans as observed, then each with one input group taken from the other."""
    groups = [group for group in INPUT_GROUPS if group != WRENCH or F.WRENCH_WINDOW_KEY in at_event.observation]
    cases = {
        f"step {before.step} (before), as observed": before.observation,
        f"step {at_event.step} ({event}), as observed": at_event.observation,
    }
    for group in groups:
        cases[f"step {at_event.step} with the {group} of step {before.step}"] = swapped(at_event.observation, before.observation, group)
    for group in groups:
        cases[f"step {before.step} with the {group} of step {at_event.step}"] = swapped(before.observation, at_event.observation, group)
    return {name: replan(policy, postprocessor, observation, draws, seed) for name, observation in cases.items()}


def probe_event(checkpoint: str | Path, task: str, scenario: str | None, seed: int, draws: int = 32,
                image_size: int | None = None, device: str = "cpu", max_steps: int | None = None,
                event: str = RELEASE, scene: str = "lab") -> EventReport:
    """Roll ``checkpoint`` on ``seed`` in ``scene`` (as ``umift rollout`` does) and probe the first ``event`` (``release``
    of a held object, or ``soften`` while holding it)."""
    from lerobot_umift.evaluation.rollout import load_policy, rollout_episodes

    if draws < 1:
        raise ValueError(f"draws must be at least 1, got {draws}")
    if event not in EVENTS:
        raise ValueError(f"unknown event {event!r}; one of {EVENTS}")
    loaded = load_policy(checkpoint, device)
    (trace,) = rollout_episodes(checkpoint, task, scenario, [seed], image_size, device, max_steps, keep_plans=True,
                                loaded=loaded, scene=scene)
    if not trace.plans:
        raise ValueError(f"{checkpoint} exposes no re-plans (last_plan_observation): probe-release reads acp_umift policies")
    forces = tuple(float(plan.action[GRASP_FORCE_INDEX]) for plan in trace.plans)
    stiffnesses = tuple(float(plan.action[STIFFNESS_INDEX]) for plan in trace.plans) if event == SOFTEN else None
    outcome = trace.outcome + (f" ({trace.detail})" if trace.detail else "") + f" after {trace.steps} steps"
    steps = tuple(plan.step for plan in trace.plans)
    index = first_softening(stiffnesses, forces) if event == SOFTEN else first_release(forces)
    if index is None:
        return EventReport(seed, outcome, steps, forces, event, stiffnesses)
    policy, _, postprocessor = loaded
    before, at_event = trace.plans[index - 1], trace.plans[index]
    cases = counterfactual_cases(policy, postprocessor, before, at_event, draws, event=event)
    return EventReport(seed, outcome, steps, forces, event, stiffnesses, at_event.step, before.step, cases)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``umift probe-release``."""
    check_policy_and_scene(args.checkpoint, args.task, args.scenario, args.scene)
    if args.event == SOFTEN:
        variant = json.loads((Path(args.checkpoint) / "config.json").read_text()).get("variant")
        if variant != "acp":
            raise SystemExit(f"{args.checkpoint} is the {variant!r} variant, which commands no stiffness (it is always "
                             "stiff): --event soften reads acp-variant policies; use --event release")
    report = probe_event(args.checkpoint, args.task, args.scenario, args.seed, args.draws, args.image_size, args.device,
                         args.max_steps, args.event, args.scene)
    print("\n".join(report.lines()))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift probe-release``."""
    parser = subparsers.add_parser(
        "probe-release", help="which input makes a policy let go of a held object, or go soft holding it, in a rollout"
    )
    add_policy_in_sim_arguments(parser)
    parser.add_argument("--scenario", default=None, help="a test scenario of the task (SPEC 7)")
    parser.add_argument("--seed", type=int, default=0, help="the env seed (lerobot-eval's --seed gives the same scene)")
    parser.add_argument("--draws", type=int, default=32, help="noise draws per counterfactual re-plan")
    parser.add_argument("--event", choices=EVENTS, default=RELEASE,
                        help=f"release: the first plan below {RELEASED_BELOW_N:.0f} N of grasp force after one above "
                             f"{HELD_ABOVE_N:.0f} N; soften: the first plan below {SOFT_BELOW_N_PER_M:.0f} N/m of "
                             f"stiffness after a stiffer one, holding above {HELD_ABOVE_N:.0f} N (acp variant)")
    parser.set_defaults(func=run)
