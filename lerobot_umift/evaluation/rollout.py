"""Roll a trained policy in a sim task and keep what ``lerobot-eval`` does not: forces and how episodes end.

The policy sees exactly what ``lerobot-eval`` gives it (the dataset layout, via
:func:`lerobot_umift.deploy.observation.policy_inputs`); each step the fused external contact
force at the TCP and the grasp force are logged, for the report's force plots, and each episode's
outcome is kept: success, a safety stop (with the limit that tripped), the task's own failure, or
the step limit, with the task's line on how far the episode got (:meth:`Task.progress`: how close the
bulb came to the socket, where the slice met the spike, the ink left). ``umift rollout`` prints them
episode by episode.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_umift.features import RGB_KEY
from lerobot_umift.sim.outcome import (
    ENDED_WITHOUT_SUCCESS,
    SAFETY_STOP,
    STEP_LIMIT,
    SUCCESS,
    episode_outcome,
)

__all__ = ["ENDED_WITHOUT_SUCCESS", "SAFETY_STOP", "STEP_LIMIT", "SUCCESS", "ForceTrace", "episode_outcome"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Plan:
    """One re-plan of a rollout: the step it was made at, the observation stack it read, the action it executed then."""

    step: int
    observation: dict  # key -> (1, n_obs_steps, ...) tensor, preprocessed as the policy read it
    action: np.ndarray  # the chunk's first action, postprocessed (21-D for acp_umift)


@dataclass
class ForceTrace:
    """One rollout's forces at the policy rate."""

    time_s: np.ndarray
    contact_force_n: np.ndarray  # |f| of both finger wrenches fused at the TCP, minus the squeeze (which cancels)
    grasp_force_n: np.ndarray
    is_success: bool
    steps: int
    outcome: str = ""  # see :func:`episode_outcome`; empty in a trace saved before outcomes were kept
    detail: str = ""  # the safety event's description for a safety stop
    seed: int | None = None
    progress: str = ""  # the task's one line on how far the episode got (Task.progress; not saved)
    step_log: list[dict[str, float]] = field(default_factory=list)  # with log_steps: evaluation.step_log rows (not saved)
    plans: list[Plan] = field(default_factory=list)  # with keep_plans: every re-plan of the episode (not saved)

    def save(self, path: str | Path) -> Path:
        """Write as .npz."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, time_s=self.time_s, contact_force_n=self.contact_force_n, grasp_force_n=self.grasp_force_n,
                 is_success=self.is_success, steps=self.steps, outcome=self.outcome, detail=self.detail,
                 **({} if self.seed is None else {"seed": self.seed}))
        return path

    @classmethod
    def load(cls, path: str | Path) -> ForceTrace:
        """Read a saved trace."""
        data = np.load(path)
        text = {key: str(data[key]) if key in data else "" for key in ("outcome", "detail")}
        seed = int(data["seed"]) if "seed" in data else None
        return cls(data["time_s"], data["contact_force_n"], data["grasp_force_n"], bool(data["is_success"]), int(data["steps"]),
                   **text, seed=seed)


def load_policy(path: str | Path, device: str = "cpu"):
    """(policy, preprocessor, postprocessor) from a ``pretrained_model`` folder, as lerobot-eval loads them."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    config = PreTrainedConfig.from_pretrained(path)
    config.device = device
    policy = get_policy_class(config.type).from_pretrained(path, config=config)
    policy.to(device)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        config, pretrained_path=str(path), preprocessor_overrides={"device_processor": {"device": device}}
    )
    return policy, preprocessor, postprocessor


def trained_image_size(config) -> int:
    """The camera side the policy was trained on: its RGB input feature's (C, H, W) shape, which is the
    recorded dataset's image size (the backbone's own ``image_size`` may differ: it resizes to that)."""
    feature = config.input_features.get(RGB_KEY)
    if feature is None:
        raise ValueError(f"the policy has no {RGB_KEY} input: pass the camera size (--image-size)")
    height, width = feature.shape[-2:]
    if height != width:
        raise ValueError(f"the policy was trained on {height}x{width} images; the sim cameras are square: "
                         "pass the camera size (--image-size)")
    return int(height)


def rollout_episodes(
    policy_path: str | Path,
    task: str = "WhiteboardWipe-v0",
    scenario: str | None = None,
    seeds: Iterable[int] = (0,),
    image_size: int | None = None,
    device: str = "cpu",
    max_steps: int | None = None,
    log_steps: bool = False,
    keep_plans: bool = False,
    loaded: tuple | None = None,
    scene: str = "lab",
) -> Iterator[ForceTrace]:
    """One episode of the policy per seed (policy and env loaded once), each with its forces and outcome.

    The torch generator is seeded with the episode's seed, so a rerun samples the same actions;
    ``lerobot-eval`` draws its own diffusion noise, so its successes on the same env seeds can differ.
    With ``log_steps``, each trace's ``step_log`` holds one :func:`~lerobot_umift.evaluation.step_log.step_row`
    per step. With ``keep_plans``, each trace's ``plans`` holds every re-plan (:class:`Plan`; acp_umift
    policies only, which expose ``last_plan_observation``). ``image_size`` (the cameras' side) defaults to
    the one the policy was trained on. ``loaded`` is :func:`load_policy`'s ``(policy, preprocessor,
    postprocessor)`` of ``policy_path`` when the caller already holds it (it is then not loaded again).
    ``scene`` is the surroundings the cameras see (:mod:`lerobot_umift.sim.scenes_wild`: ``lab``, ``wild_00`` ..
    ``wild_14``, ``wild_test``), as ``lerobot-eval --env.scene``.
    """
    import torch

    from lerobot_umift.deploy.observation import policy_inputs
    from lerobot_umift.evaluation.step_log import fused_forces, step_row
    from lerobot_umift.sim.env import UmiftEnv

    policy, preprocessor, postprocessor = loaded or load_policy(policy_path, device)
    if image_size is None:
        image_size = trained_image_size(policy.config)
    else:
        trained = policy.config.input_features.get(RGB_KEY)
        if trained is not None and tuple(trained.shape[-2:]) != (image_size, image_size):
            logger.warning("cameras at %d px for a policy trained on %s images, as --image-size asks",
                           image_size, "x".join(map(str, trained.shape[-2:])))
            policy.accepts_other_image_sizes = True
    env = UmiftEnv(task, scenario=scenario, observation_height=image_size, observation_width=image_size, scene=scene)
    geometry = env.loop_config.geometry
    depth_unit = getattr(policy.config, "depth_unit", "mm")
    limit = min(env.task_impl.max_episode_steps, max_steps or env.task_impl.max_episode_steps)
    try:
        for seed in seeds:
            torch.manual_seed(seed)
            observation, info = env.reset(seed=seed)
            policy.reset()
            times, contact, grasp, rows, plans, infos = [], [], [], [], [], []
            steps, ended = 0, False
            for steps in range(1, limit + 1):
                inputs = policy_inputs(observation["agent_pos"], observation["pixels"]["rgb"], observation["depth"] / 1000.0,
                                       observation["wrench_window"], depth_unit)
                batch = {key: torch.from_numpy(value).unsqueeze(0) for key, value in inputs.items()}
                batch["task"] = [env.task_description]
                with torch.inference_mode():
                    action = postprocessor(policy.select_action(preprocessor(batch)))
                executed = action.squeeze(0).cpu().numpy()
                planned = getattr(policy, "last_plan_observation", None)
                if keep_plans and planned is not None and (not plans or planned is not plans[-1].observation):
                    plans.append(Plan(steps, planned, executed.copy()))
                observation, _, terminated, truncated, info = env.step(executed)
                infos.append(info)
                state = observation["agent_pos"]
                contact_force, grasp_force = fused_forces(state, geometry)
                times.append(env.sim.time_s)
                contact.append(contact_force)
                grasp.append(grasp_force)
                if log_steps:
                    rows.append(step_row(steps, env.sim.time_s, state, executed, info, geometry))
                if terminated or truncated:
                    ended = True
                    break
            outcome = episode_outcome(info, ended)
            yield ForceTrace(np.asarray(times), np.asarray(contact), np.asarray(grasp), bool(info.get("is_success", False)),
                             steps, outcome, str(info.get("safety_event") or "") if outcome == SAFETY_STOP else "", seed,
                             env.task_impl.progress(infos), rows, plans)
    finally:
        env.close()


def rollout_forces(
    policy_path: str | Path,
    task: str = "WhiteboardWipe-v0",
    scenario: str | None = None,
    seed: int = 0,
    image_size: int | None = None,
    device: str = "cpu",
    max_steps: int | None = None,
) -> ForceTrace:
    """One episode of the policy, with the forces logged each step."""
    return next(iter(rollout_episodes(policy_path, task, scenario, [seed], image_size, device, max_steps)))


def outcome_summary(traces: Iterable[ForceTrace]) -> str:
    """``"4/10 success; safety_stop 2, too_many_wipes 1, ..."``: successes first, then the other outcomes by count."""
    traces = list(traces)
    counts = Counter(trace.outcome for trace in traces)
    others = ", ".join(f"{name} {count}" for name, count in counts.most_common() if name != SUCCESS)
    return f"{counts.get(SUCCESS, 0)}/{len(traces)} success" + (f"; {others}" if others else "")


class NotAPolicyFolderError(ValueError):
    """A checkpoint path that holds no finished lerobot-train policy."""


def check_policy_folder(checkpoint: str | Path) -> None:
    """Refuse, with the fix, a folder that holds no policy lerobot-train finished writing."""
    if not (Path(checkpoint) / "config.json").is_file():
        raise NotAPolicyFolderError(f"{checkpoint} is not a policy folder (no config.json): pass the pretrained_model folder "
                                    "lerobot-train wrote, e.g. outputs/train/checkpoints/last/pretrained_model")
    if not (Path(checkpoint) / "model.safetensors").is_file():
        raise NotAPolicyFolderError(f"{checkpoint} has a config.json but no model.safetensors: an unfinished checkpoint? "
                                    "Pass one that lerobot-train finished writing (checkpoints/<step>/pretrained_model)")


def check_policy_and_scene(checkpoint: str | Path, task: str, scenario: str | None, scene: str = "lab") -> None:
    """Refuse, with the fix, a folder that is not a policy and an unknown task, scenario or scene, before the policy loads."""
    try:
        check_policy_folder(checkpoint)
    except NotAPolicyFolderError as error:
        raise SystemExit(str(error)) from None
    from lerobot_umift.sim.tasks.base import UnknownNameError, task_class

    try:
        task_class(task)(scenario)
    except UnknownNameError as error:
        raise SystemExit(f"{error} (--task, --scenario)") from None
    from lerobot_umift.sim.scenes_wild import UnknownSceneError, check_scene

    try:
        check_scene(scene)
    except UnknownSceneError as error:
        raise SystemExit(f"{error} (--scene)") from None


def check_forces_folder(folder: Path, checkpoint: str | Path, task: str, scenario: str) -> None:
    """Refuse a ``--forces-out`` eval folder laid out for another task, policy variant or scenario than this
    rollout's (``umift report`` would plot the trace as that run's); a folder of any other layout is taken as is."""
    from lerobot_umift.evaluation.report import ReportError, layout_of

    try:
        laid_out_as = layout_of(folder)
    except ReportError:
        return
    variant = json.loads((Path(checkpoint) / "config.json").read_text()).get("variant", "acp")
    if laid_out_as != (task, variant, scenario):
        raise SystemExit(
            f"--forces-out {folder} is the eval folder of {'/'.join(laid_out_as)} (task/variant/scenario), and this "
            f"rollout is the {variant} checkpoint on {task}/{scenario}: umift report would plot it as that run's. "
            f"Pass the folder of this rollout's lerobot-eval, .../{task}/{variant}/{scenario}"
        )


def add_policy_in_sim_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments every command that rolls a checkpoint in a sim task takes: the checkpoint, the task, the
    surroundings, the cameras' size, the device and a step limit (the scenario and seeds are each command's own)."""
    parser.add_argument("checkpoint", help="a pretrained_model folder written by lerobot-train")
    parser.add_argument("--task", default="WhiteboardWipe-v0", help="the sim task (as --env.task of lerobot-eval)")
    parser.add_argument("--scene", default="lab",
                        help="what the cameras see around the task: lab, wild_00 .. wild_14 or wild_test (as --env.scene)")
    parser.add_argument("--image-size", type=int, default=None,
                        help="camera height and width (default: the image size of the policy's training dataset)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--max-steps", type=int, default=None, help="end an episode after this many policy steps")


def run(args: argparse.Namespace) -> int:
    """Entry point of ``umift rollout``."""
    for flag, value in (("--episodes", args.episodes), ("--max-steps", args.max_steps), ("--image-size", args.image_size)):
        if value is not None and value < 1:
            raise SystemExit(f"{flag} must be at least 1, got {value}")
    check_policy_and_scene(args.checkpoint, args.task, args.scenario, args.scene)
    if args.forces_out is not None:
        check_forces_folder(Path(args.forces_out), args.checkpoint, args.task, args.scenario)
    from lerobot_umift.evaluation.step_log import write_step_log

    seeds = range(args.seed, args.seed + args.episodes)
    traces = []
    episodes = rollout_episodes(args.checkpoint, args.task, args.scenario, seeds, args.image_size, args.device, args.max_steps,
                                log_steps=args.steps_out is not None, scene=args.scene)
    for trace in episodes:
        traces.append(trace)
        if args.steps_out is not None:
            write_step_log(trace.step_log, Path(args.steps_out) / f"steps_seed{trace.seed}.csv")
        print(f"seed {trace.seed}: {trace.outcome} after {trace.steps} steps" + (f" ({trace.detail})" if trace.detail else "")
              + (f"; {trace.progress}" if trace.progress else ""), flush=True)
        if args.forces_out is not None and len(traces) == 1:
            trace.save(Path(args.forces_out) / "forces.npz")
    print(outcome_summary(traces))
    if args.forces_out is not None:
        print(f"force trace of seed {args.seed}: {Path(args.forces_out) / 'forces.npz'}")
    if args.steps_out is not None:
        print(f"per-step logs: {Path(args.steps_out) / 'steps_seed<SEED>.csv'}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift rollout``."""
    parser = subparsers.add_parser(
        "rollout", help="roll a checkpoint in a sim task and print how each episode ended (success, safety stop, ...)"
    )
    add_policy_in_sim_arguments(parser)
    parser.add_argument("--scenario", default="normal", help="a test scenario of the task (SPEC 7)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes, on env seeds SEED, SEED+1, ...")
    parser.add_argument("--seed", type=int, default=1000, help="the first env seed (lerobot-eval's --seed gives the same scenes)")
    parser.add_argument("--forces-out", default=None,
                        help="folder for the first episode's forces.npz (an eval folder of umift report gets its force plot)")
    parser.add_argument("--steps-out", default=None,
                        help="folder for one CSV per episode, a row per step: commanded stiffness, spring offset and grasp "
                             "force, each finger's measured force, the task's info (steps_seed<SEED>.csv)")
    parser.set_defaults(func=run)
