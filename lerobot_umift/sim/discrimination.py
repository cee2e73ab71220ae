"""``umift sim-discrimination``: do the three tasks fail the way the paper's baselines fail?

Three checks, each against the expert on the same seeds (SPEC 7 failure modes):

- Skewering, grasp force removed: the expert's own closed-loop trajectory, but its grasp-force
  target replaced by 0, so the fingers hold the slice with the fixed position-only squeeze its
  width target gives (the DP baseline's gripper). The spike's load then makes the slice slip or
  turn in the grasp.
- Bulb insertion, compliance removed, two ways:
  1. closed loop: the expert's plan (from its few-mm-off estimate of the socket height) run
     through stiff position control, each press force turned into a position offset below the
     expected surface (``BulbExpertConfig(stiff=True)``): the height error becomes a lost
     contact, a search that never feels the pins drop, or too little / too much force;
  2. open loop: the expert's episode is recorded, then the same seed is replayed with the socket
     moved by a few mm in height: once with the compliant ACP actions, once as the recorded TCP
     poses under stiff position control. This is the milder test (the spring and the fingertip
     compliance absorb part of the shift); its rates are printed beside the first.
- Wiping, compliance removed: the expert's episode replayed open loop on the same seed with the
  board moved by a few mm in height, once with the compliant ACP actions (the press is a spring
  force, k x offset, which a few mm change by a few newtons), once as the recorded TCP poses under
  stiff position control (they hold the felt under 2 mm into the board: a board that much lower is
  not pressed at all, a higher one is pressed harder).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lerobot_umift.control.stiffness import K_MAX_N_PER_M
from lerobot_umift.features import ACP_ACTION_SLICES
from lerobot_umift.sim.outcome import episode_outcome

HEIGHT_SHIFT_M = 0.003  # half range of the socket / board height change for the replays


@dataclass
class Rates:
    """Success count and failure reasons of one condition."""

    name: str
    successes: int = 0
    episodes: int = 0
    failures: Counter = field(default_factory=Counter)

    def add(self, info: dict) -> None:
        """Count one episode's final info."""
        self.episodes += 1
        if info.get("is_success"):
            self.successes += 1
        else:
            self.failures[episode_outcome(info, ended=bool(info.get("terminated")))] += 1

    @property
    def rate(self) -> float:
        """Success fraction."""
        return self.successes / self.episodes if self.episodes else float("nan")

    def line(self) -> str:
        """One row of the report."""
        reasons = ", ".join(f"{k} {v}" for k, v in self.failures.most_common())
        return f"  {self.name:44s} {self.successes:3d}/{self.episodes:<3d} = {100 * self.rate:5.1f} %   {reasons}"


def skewer_rates(seeds, scenario: str = "normal") -> tuple[Rates, Rates]:
    """(expert, position-only grasp) rates on SkewerZucchini-v0."""
    from lerobot_umift.sim.env import UmiftEnv
    from lerobot_umift.sim.experts import SkewerExpert, SkewerExpertConfig, run_episode

    env = UmiftEnv("SkewerZucchini-v0", scenario=scenario, cameras=False)
    expert_rates = Rates("expert (grasp force regulated)")
    weak_rates = Rates("position-only grasp (grasp force target 0)")
    for seed in seeds:
        expert_rates.add(run_episode(env, SkewerExpert(seed=seed), seed=seed))
        weak_rates.add(run_episode(env, SkewerExpert(SkewerExpertConfig(grasp_force_override_n=0.0), seed=seed), seed=seed))
    env.close()
    return expert_rates, weak_rates


def record_expert(env, expert, seed: int) -> tuple[dict, list[np.ndarray], list[np.ndarray]]:
    """Roll ``expert`` on ``seed``; returns its final info, its actions and the measured TCP pose after each step."""
    env.reset(seed=seed)
    expert.reset(env, seed=seed)
    actions, poses = [], []
    info: dict = {}
    for _ in range(env.task_impl.max_episode_steps):
        action = expert.act()
        _, _, terminated, truncated, info = env.step(action)
        actions.append(action)
        poses.append(env.backend.tcp_pose())
        if terminated or truncated:
            break
    return {**info, "terminated": bool(terminated)}, actions, poses


def replay(env, seed: int, actions: list[np.ndarray], move_world: Callable[[float], None], shift_m: float, hold_steps: int = 20) -> dict:
    """Replay ``actions`` open loop on ``seed`` after ``move_world(shift_m)``; holds the last action a while."""
    env.reset(seed=seed)
    move_world(shift_m)
    info: dict = {}
    terminated = False
    for action in actions + [actions[-1]] * hold_steps:
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return {**info, "terminated": bool(terminated)}


def _shift(seed: int, shift_m: float) -> float:
    """The height change a replay of ``seed`` meets, uniform in +-``shift_m`` (its own stream, not the env's)."""
    return float(np.random.default_rng(10_000 + seed).uniform(-shift_m, shift_m))


def stiff_actions(actions: list[np.ndarray], poses: list[np.ndarray]) -> list[np.ndarray]:
    """The recorded TCP poses as stiff position targets (reference = virtual, k_max), same width and grasp force."""
    from lerobot_umift.sim.env import acp_action

    out = []
    for action, pose in zip(actions, poses):
        width = float(action[ACP_ACTION_SLICES["gripper_width_m"]][0])
        force = float(action[ACP_ACTION_SLICES["grasp_force_n"]][0])
        out.append(acp_action(pose, pose, K_MAX_N_PER_M, width, force))
    return out


def shifted_replay_rates(
    env, make_expert: Callable[[int], object], seeds, move_world: Callable[[float], None], surface: str, expert_label: str,
    shift_m: float,
) -> tuple[Rates, Rates, Rates]:
    """(expert, compliant replay, stiff replay) rates: each seed's expert episode, then replayed open loop twice after
    ``move_world`` moved the contact ``surface`` by up to +-``shift_m`` (the same change for both replays)."""
    expert_rates = Rates(expert_label)
    compliant_rates = Rates(f"replay, compliant, {surface} +-{1000 * shift_m:.0f} mm")
    stiff_rates = Rates(f"replay, stiff position control, +-{1000 * shift_m:.0f} mm")
    for seed in seeds:
        info, actions, poses = record_expert(env, make_expert(seed), seed)
        expert_rates.add(info)
        shift = _shift(seed, shift_m)
        compliant_rates.add(replay(env, seed, actions, move_world, shift))
        stiff_rates.add(replay(env, seed, stiff_actions(actions, poses), move_world, shift))
    return expert_rates, compliant_rates, stiff_rates


def bulb_rates(seeds, scenario: str = "normal", shift_m: float = HEIGHT_SHIFT_M) -> tuple[Rates, Rates, Rates, Rates]:
    """(expert, stiff closed loop, compliant replay, stiff replay) rates on BulbInsertion-v0.

    The replays meet a socket moved by up to +-``shift_m`` in height.
    """
    from lerobot_umift.sim.env import UmiftEnv
    from lerobot_umift.sim.experts import BulbExpert, BulbExpertConfig, run_episode

    seeds = list(seeds)  # walked twice
    env = UmiftEnv("BulbInsertion-v0", scenario=scenario, cameras=False)
    stiff_loop_rates = Rates("same plan, stiff position control")
    for seed in seeds:
        stiff_loop_rates.add(run_episode(env, BulbExpert(BulbExpertConfig(stiff=True), seed=seed), seed=seed))
    expert_rates, compliant_rates, stiff_rates = shifted_replay_rates(
        env, lambda seed: BulbExpert(seed=seed), seeds, env.task_impl.offset_socket_height, "socket",
        "expert (compliant, haptic search)", shift_m,
    )
    env.close()
    return expert_rates, stiff_loop_rates, compliant_rates, stiff_rates


def wipe_rates(seeds, scenario: str = "normal", shift_m: float = HEIGHT_SHIFT_M) -> tuple[Rates, Rates, Rates]:
    """(expert, compliant replay, stiff replay) rates on WhiteboardWipe-v0; the replays meet a board moved by up to +-``shift_m``."""
    from lerobot_umift.sim.env import UmiftEnv
    from lerobot_umift.sim.experts import WipeExpert

    env = UmiftEnv("WhiteboardWipe-v0", scenario=scenario, cameras=False)
    rates = shifted_replay_rates(
        env, lambda seed: WipeExpert(seed=seed), seeds, env.task_impl.offset_board_height, "board", "expert (compliant press)", shift_m
    )
    env.close()
    return rates


def run(args: argparse.Namespace) -> int:
    """Print the discrimination rates of the chosen tasks."""
    import logging

    import lerobot_umift.sim  # noqa: F401 - registers the envs

    if not args.verbose:
        # the stiff runs trip the force limit on purpose; each stop is counted in the table instead
        logging.getLogger("lerobot_umift.control.loop").setLevel(logging.CRITICAL)

    seeds = range(args.seed, args.seed + args.episodes)
    start = time.perf_counter()
    if args.task in ("all", "SkewerZucchini-v0"):
        print(f"SkewerZucchini-v0 [{args.skewer_scenario}], {args.episodes} seeds from {args.seed}:")
        for rates in skewer_rates(seeds, args.skewer_scenario):
            print(rates.line())
    if args.task in ("all", "BulbInsertion-v0"):
        print(f"BulbInsertion-v0 [{args.bulb_scenario}], {args.episodes} seeds from {args.seed}:")
        for rates in bulb_rates(seeds, args.bulb_scenario, args.shift_mm / 1000.0):
            print(rates.line())
    if args.task in ("all", "WhiteboardWipe-v0"):
        print(f"WhiteboardWipe-v0 [{args.wipe_scenario}], {args.episodes} seeds from {args.seed}:")
        for rates in wipe_rates(seeds, args.wipe_scenario, args.shift_mm / 1000.0):
            print(rates.line())
    print(f"({time.perf_counter() - start:.1f} s)")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift sim-discrimination``."""
    parser = subparsers.add_parser(
        "sim-discrimination", help="expert vs position-only grasp (skewering) and vs stiff control (bulb, wiping): success rates side by side"
    )
    parser.add_argument("--task", default="all", choices=("all", "SkewerZucchini-v0", "BulbInsertion-v0", "WhiteboardWipe-v0"), help="which check to run")
    parser.add_argument("--episodes", type=int, default=20, help="seeds per condition")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--skewer-scenario", default="normal", help="SkewerZucchini-v0 scenario")
    parser.add_argument("--bulb-scenario", default="normal", help="BulbInsertion-v0 scenario")
    parser.add_argument("--wipe-scenario", default="normal", help="WhiteboardWipe-v0 scenario")
    parser.add_argument("--shift-mm", type=float, default=1000 * HEIGHT_SHIFT_M, help="socket / board height change of the bulb and wiping replays (+- mm)")
    parser.add_argument("--verbose", action="store_true", help="also log every safety stop as it happens")
    parser.set_defaults(func=run)
