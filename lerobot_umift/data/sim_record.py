"""``umift sim-record``: scripted-expert demonstrations in simulation, written like a device recording.

Each episode's simulated sensor streams (wrist RGB-D, TCP pose, gripper width, the 360 Hz finger
wrenches) become a :class:`RawSession` and go through the converter's writer
(:func:`lerobot_umift.data.converter.write_episodes`): the same frame assembly, features and
dataset card as ``lerobot-record --robot.type=umi_ft_handheld``. Only successful demonstrations
are kept (as with human demonstrations); a failed seed is replaced by the next one. An episode
depends on its seed alone (the env's scene, the expert's draws and the execution noise are all
seeded with it), so recording that seed by itself gives the same episode again.

A demonstration does not stop at the instant the task reports success: the expert goes on for
``tail_steps`` more steps (1 s by default), as a person finishes the stroke or keeps pushing for a
moment after the bulb lights. Cut at the success instant, the last frames would be the ones where
the force peaks, the centred force smoothing of the labels (SPEC 5) would see only half its window
there, and a policy (which acts one step behind the recorded pose) would learn to stop just short
of success: replaying the labels of such cut demonstrations from the same seeds succeeded on 0/5
wiping and 0/5 skewering seeds, and 1/5 bulb seeds.
"""

from __future__ import annotations

import argparse
import functools
import logging
import math
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lerobot_umift.recording.session import RawSession

if TYPE_CHECKING:
    from lerobot_umift.sim.experts.noise import ExecutionNoiseConfig

logger = logging.getLogger(__name__)

# Camera, pose and width are stamped this long before the step boundary they were rendered at, so
# a frame at the boundary takes them (latest at or before) however the float times round.
CAMERA_LEAD_S = 5e-4
# Steps recorded after the first success (1 s at the envs' 10 Hz).
DEFAULT_TAIL_STEPS = 10


class SimRecordArgumentError(ValueError):
    """A ``umift sim-record`` argument that cannot be recorded; refused before anything is written."""


def check_sim_record_arguments(task: str, scenario: str | None, episodes: int, root, image_size: int, seed: int,
                               max_attempts_per_episode: int) -> None:
    """Refuse, naming the flag, what would fail part-way (or write a folder that later commands refuse)."""
    from lerobot_umift.data.converter import check_new_root
    from lerobot_umift.sim.tasks.base import task_class

    for flag, value, least in (("--episodes", episodes, 1), ("--image-size", image_size, 1), ("--seed", seed, 0),
                               ("--max-failed-seeds", max_attempts_per_episode, 1)):
        if value < least:
            raise SimRecordArgumentError(f"{flag} must be at least {least}, got {value}")
    task_class(task)(scenario)  # an unknown task or scenario names the valid ones
    check_new_root(root)


class ExpertGaveUpError(RuntimeError):
    """The scripted expert failed ``max_attempts_per_episode`` seeds in a row; the episodes before are kept."""


@dataclass
class SimRecordReport:
    """Seeds tried and kept; per kept episode its steps and the step that first reported success."""

    kept_seeds: list[int] = field(default_factory=list)
    failed_seeds: list[int] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    success_steps: list[int] = field(default_factory=list)


def record_episode(
    env, expert, seed: int, max_steps: int | None = None, tail_steps: int = DEFAULT_TAIL_STEPS
) -> tuple[RawSession, dict]:
    """Roll the expert once from ``reset(seed)`` and return its streams as a session plus the final info.

    After the first step that reports success the expert goes on for ``tail_steps`` steps (the env is
    stepped past its success termination). The returned info is the last step's, with
    ``is_success`` true when success was reached and the tail ended without a failure (safety stop,
    diverged physics, a task failure), ``steps`` the env steps taken (the session holds one more
    frame, the reset observation) and ``success_step`` the step that first reported success (0 if none).
    """
    if tail_steps < 0:
        raise ValueError(f"tail_steps must be >= 0, got {tail_steps}")
    inner = env.unwrapped
    observation, info = env.reset(seed=seed)
    expert.reset(env, seed=seed)
    rgb_times, rgbs, depths, poses, widths = [], [], [], [], []
    wrench_times: list[np.ndarray] = []
    wrenches: list[np.ndarray] = []
    last_wrench_time = -np.inf

    def collect(observation) -> None:
        nonlocal last_wrench_time
        time_s = inner.sim.time_s - CAMERA_LEAD_S
        rgb_times.append(time_s)
        rgbs.append(observation["pixels"]["rgb"].copy())
        depths.append(observation["depth"][..., 0] / 1000.0)  # the env gives mm, sessions hold metres
        poses.append(inner.backend.tcp_pose())
        widths.append(inner.backend.gripper_width_m())
        times, values = inner.backend.wrench_history(256)
        new = times > last_wrench_time
        if new.any():
            wrench_times.append(times[new])
            wrenches.append(values[new])
            last_wrench_time = float(times[new][-1])

    collect(observation)
    limit = env.spec.max_episode_steps if getattr(env, "spec", None) and env.spec.max_episode_steps else inner.task_impl.max_episode_steps
    limit = min(limit, max_steps) if max_steps else limit
    steps = success_step = 0
    for steps in range(1, limit + 1):
        observation, _, terminated, truncated, info = env.step(expert.act(observation))
        collect(observation)
        if info.get("is_success") and not success_step:
            success_step = steps
        failed = bool(info.get("failure") or info.get("safety_event"))
        if failed or (success_step and steps - success_step >= tail_steps):
            break
        if (terminated or truncated) and not success_step:
            break
    info = {**info, "is_success": bool(success_step) and not failed, "success_step": success_step}
    times = np.asarray(rgb_times)
    all_wrench_times = np.concatenate(wrench_times) if wrench_times else np.zeros(0)
    all_wrenches = np.concatenate(wrenches) if wrenches else np.zeros((0, 12))
    session = RawSession(
        rgb_times_s=times,
        rgb=np.asarray(rgbs, dtype=np.uint8),
        depth_times_s=times,
        depth_m=np.asarray(depths, dtype=np.float32),
        pose_times_s=times,
        world_T_camera=np.asarray(poses),  # with camera_T_tcp = identity this is the TCP pose
        wrench_times_s=all_wrench_times,
        wrench_left=all_wrenches[:, :6],
        wrench_right=all_wrenches[:, 6:],
        width_times_s=times,
        width_m=np.asarray(widths),
    )
    return session, {**info, "steps": steps}


def sim_record(
    task: str,
    scenario: str | None,
    episodes: int,
    repo_id: str,
    root: str,
    image_size: int = 96,
    seed: int = 0,
    scene: str | list[str] | None = None,
    max_attempts_per_episode: int = 5,
    progress: bool = True,
    tail_steps: int = DEFAULT_TAIL_STEPS,
    execution_noise: ExecutionNoiseConfig | None = None,
    expert_settings: dict[str, str] | None = None,
):
    """Record ``episodes`` successful expert demonstrations; returns (ConversionSummary, SimRecordReport).

    ``scene`` is one scene name, a list of them, or ``wild`` (the 15 in-the-wild training scenes):
    with several, the episodes are split into equal consecutive blocks, one scene per block.
    ``tail_steps``: steps recorded after the first success (see the module docstring).
    ``execution_noise``: a slow random offset on the expert's commanded positions
    (:mod:`lerobot_umift.sim.experts.noise`), so the demonstrations show states off the expert's path
    and the way back; off by default. A failed seed is replaced by the next one; after
    ``max_attempts_per_episode`` failures in a row :class:`ExpertGaveUpError` is raised, and the episodes
    recorded before stay in ``root`` as a finished dataset.
    ``expert_settings``: field name -> value text overriding the expert's config defaults
    (:mod:`lerobot_umift.sim.experts.settings`), checked before anything is written.
    """
    import gymnasium as gym

    import lerobot_umift.sim  # noqa: F401 - registers the envs
    from lerobot_umift.data.converter import ConvertConfig, write_episodes
    from lerobot_umift.sim.experts.noise import NoisyExpert
    from lerobot_umift.sim.experts.settings import make_expert

    check_sim_record_arguments(task, scenario, episodes, root, image_size, seed, max_attempts_per_episode)
    expert = make_expert(task, expert_settings, seed=seed)  # before anything is written: a bad setting stops here
    scene_of_episode = episode_scenes(scene, episodes)
    kwargs = {"scenario": scenario, "observation_height": image_size, "observation_width": image_size}
    envs: dict[str | None, object] = {}

    def env_for(episode: int):
        name = scene_of_episode[episode]
        if name not in envs:
            for old in envs.values():  # one scene at a time: blocks are consecutive
                old.close()
            envs.clear()
            envs[name] = gym.make(f"gym_umift/{task}", **kwargs, **({"scene": name} if name is not None else {}))
        return envs[name]

    env = env_for(0)
    report = SimRecordReport()
    next_seed = [seed]
    if execution_noise is not None and execution_noise.enabled:
        expert = NoisyExpert(expert, execution_noise, seed=seed)
        advice = (f"its {execution_noise.describe()} may push it past what it can recover from: "
                  "lower --execution-noise-mm or --execution-noise-deg")
    else:
        advice = "the scenario may be out of its reach: try another --scenario or --seed"
    if expert_settings:
        advice += f" (or check --expert-setting {', '.join(f'{k}={v}' for k, v in expert_settings.items())})"

    def loader(episode: int):
        env = env_for(episode)
        outcomes = []
        for attempt in range(1, max_attempts_per_episode + 1):
            episode_seed = next_seed[0]
            next_seed[0] += 1
            session, info = record_episode(env, expert, episode_seed, tail_steps=tail_steps)
            if info.get("is_success"):
                report.kept_seeds.append(episode_seed)
                report.steps.append(info["steps"])
                report.success_steps.append(info["success_step"])
                return session, np.eye(4)
            report.failed_seeds.append(episode_seed)
            reason = info.get("failure") or "no success"
            outcomes.append(f"{episode_seed}: {reason}")
            if attempt < max_attempts_per_episode:
                logger.warning("expert failed on seed %d (%s): trying the next seed", episode_seed, reason)
        kept = len(report.kept_seeds)
        where = (
            f"The {kept} episode(s) recorded before are kept in {root}, a finished LeRobotDataset ready to label; "
            "record more into a new --root"
            if kept
            else f"No episode was recorded: remove the empty dataset at {root} before recording there again"
        )
        raise ExpertGaveUpError(
            f"the {task} expert failed {max_attempts_per_episode} seed(s) in a row ({'; '.join(outcomes)}): {advice}. {where}"
        )

    config = ConvertConfig(
        repo_id=repo_id,
        root=root,
        fps=int(env.unwrapped.fps),
        image_height=image_size,
        image_width=image_size,
        task=env.unwrapped.task_description,
        origin=sim_origin(task, scenario, scene, seed, execution_noise, expert_settings or {}, tail_steps),
    )
    names = [f"{task}/{scenario or 'normal'}/{scene_of_episode[i] or 'lab'}/{i}" for i in range(episodes)]
    try:
        summary = write_episodes([(name, functools.partial(loader, i)) for i, name in enumerate(names)], config, progress)
    finally:
        for open_env in envs.values():
            open_env.close()
    return summary, report


def sim_origin(
    task: str,
    scenario: str | None,
    scene: str | list[str] | None,
    seed: int,
    execution_noise: ExecutionNoiseConfig | None,
    expert_settings: dict[str, str],
    tail_steps: int = DEFAULT_TAIL_STEPS,
) -> str:
    """The dataset card's account of a ``umift sim-record`` run: what to pass to record it again."""
    scenes = scene if isinstance(scene, str) else ",".join(scene) if scene else "lab"
    noise = execution_noise.describe() if execution_noise is not None else "no execution noise"
    settings = ", ".join(f"`{name}={value}`" for name, value in expert_settings.items()) or "none (the defaults)"
    return (
        f"Simulated UMI-FT demonstrations of `{task}` (scenario `{scenario or 'normal'}`, scene `{scenes}`) by its\n"
        f"scripted expert, recorded with `umift sim-record` (lerobot-umift): first seed {seed}, {noise},\n"
        f"{tail_steps} tail steps after the first success (`--tail-steps`), expert settings {settings}."
    )


def episode_scenes(scene: str | list[str] | None, episodes: int) -> list[str | None]:
    """The scene of each episode: ``None`` (the env default), one name, a list, or ``wild`` (all training scenes).

    Several scenes share the episodes in consecutive blocks whose sizes differ by at most one.
    """
    from lerobot_umift.sim.scenes_wild import SCENES, TRAINING_SCENES, UnknownSceneError

    if scene is None:
        return [None] * episodes
    names = list(TRAINING_SCENES) if scene == "wild" else [scene] if isinstance(scene, str) else list(scene)
    unknown = [name for name in names if name not in SCENES]
    if unknown or not names:
        raise UnknownSceneError(
            f"unknown scene(s) {unknown or names}: use lab, wild_00 .. wild_14, wild_test, a comma-separated list, or 'wild'"
        )
    return [names[i * len(names) // episodes] for i in range(episodes)]


def run(args: argparse.Namespace) -> int:
    """Entry point of ``umift sim-record``."""
    from lerobot_umift.sim.experts.noise import ExecutionNoiseConfig
    from lerobot_umift.data.converter import RootExistsError
    from lerobot_umift.sim.experts.settings import ExpertSettingError, parse_settings
    from lerobot_umift.sim.scenes_wild import UnknownSceneError
    from lerobot_umift.sim.tasks.base import UnknownNameError

    try:
        summary, report = sim_record(
            args.task, args.scenario, args.episodes, args.repo_id, args.root, args.image_size, args.seed,
            args.scene.split(",") if args.scene and "," in args.scene else args.scene,
            max_attempts_per_episode=args.max_failed_seeds,
            tail_steps=args.tail_steps,
            execution_noise=ExecutionNoiseConfig(sigma_m=args.execution_noise_mm / 1000.0, tau_s=args.execution_noise_tau_s,
                                                 sigma_yaw_rad=math.radians(args.execution_noise_deg)),
            expert_settings=parse_settings(args.expert_setting),
        )
    except (ExpertSettingError, SimRecordArgumentError, RootExistsError, UnknownNameError, UnknownSceneError) as error:
        print(f"umift sim-record: {error}", file=sys.stderr)
        return 2
    except ExpertGaveUpError as error:
        print(f"umift sim-record: {error}", file=sys.stderr)
        return 1
    for line in summary.lines():
        print(line)
    print(f"expert seeds kept: {len(report.kept_seeds)}, failed and replaced: {len(report.failed_seeds)} {report.failed_seeds or ''}")
    print(f"dataset: {args.root} (repo id {args.repo_id})")
    if args.push_to_hub:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        from lerobot_umift.data.dataset_card import hub_card_kwargs

        LeRobotDataset(args.repo_id, root=args.root).push_to_hub(**hub_card_kwargs(args.root))
        print(f"pushed to https://huggingface.co/datasets/{args.repo_id}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift sim-record``."""
    from lerobot_umift.sim.experts.settings import add_expert_setting_argument

    parser = subparsers.add_parser("sim-record", help="record scripted-expert demonstrations in simulation as a LeRobotDataset")
    parser.add_argument("--task", default="WhiteboardWipe-v0", help="task name (gym_umift/<task>)")
    parser.add_argument("--scenario", default=None, help="scenario (default: normal)")
    parser.add_argument(
        "--scene",
        default=None,
        help="surroundings: a scene name, a comma-separated list, or 'wild' (the 15 in-the-wild training scenes; "
        "episodes are split evenly); default the lab scene",
    )
    parser.add_argument("--episodes", type=int, default=20, help="successful demonstrations to record")
    parser.add_argument("--repo-id", required=True, help="dataset repo id, <user>/<name>")
    parser.add_argument("--root", required=True, help="dataset folder to create (must not exist)")
    parser.add_argument("--image-size", type=int, default=96, help="wrist camera image size (square)")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument(
        "--tail-steps", type=int, default=DEFAULT_TAIL_STEPS, help="steps the expert goes on after the first success (default 1 s)"
    )
    parser.add_argument(
        "--execution-noise-mm",
        type=float,
        default=0.0,
        help="std of a slow random offset added to the expert's commanded positions (DART-style demonstrations "
        "that leave the expert's path and come back); default 0, off",
    )
    parser.add_argument(
        "--max-failed-seeds",
        type=int,
        default=5,
        help="give up after the expert fails this many seeds in a row (each failed seed is replaced by the next; default 5)",
    )
    parser.add_argument(
        "--execution-noise-deg",
        type=float,
        default=0.0,
        help="std of a slow random yaw (about the vertical) added to the expert's commanded orientations, so the "
        "demonstrations show grasps a few degrees off square; default 0, off",
    )
    parser.add_argument("--execution-noise-tau-s", type=float, default=0.5, help="correlation time of both offsets (s)")
    add_expert_setting_argument(parser)
    parser.add_argument("--push-to-hub", action="store_true", help="push the dataset to the Hugging Face Hub afterwards")
    parser.set_defaults(func=run)
