"""``umift sim-expert``: roll the scripted expert on a sim task, print the success rate, write an mp4."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def write_mp4(path: Path, frames: list[np.ndarray], fps: int) -> None:
    """Write RGB frames to an mp4 with OpenCV (mp4v), creating the folder."""
    import cv2

    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV could not open {path} for writing (mp4v codec missing?)")
    try:
        for frame in frames:
            writer.write(np.ascontiguousarray(frame[..., ::-1]))
    finally:
        writer.release()


def _summary(info: dict) -> str:
    """The task's own progress fields of a final info, as one short string."""
    if "remaining_ink_cm2" in info:
        return f"ink left {info['remaining_ink_cm2']:5.2f} cm^2  wipes {info.get('wipe_count', 0)}"
    if "penetration_m" in info:
        return (
            f"skewered {1000 * info['penetration_m']:4.1f} mm  slip {1000 * info['slice_slip_m']:4.1f} mm  "
            f"rotation {info['max_slice_rotation_deg']:4.1f} deg"
        )
    if "lit" in info:
        return f"lit {info['lit']!s:5s}  pins at {info['pin_angle_deg']:5.1f} deg  spring {info['spring_force_n']:4.1f} N"
    return ""


def run(args: argparse.Namespace) -> int:
    """Run ``args.episodes`` expert episodes and report."""
    import gymnasium as gym

    import lerobot_umift.sim  # noqa: F401 - registers the envs
    from lerobot_umift.sim.experts import run_episode
    from lerobot_umift.sim.experts.settings import ExpertSettingError, make_expert, parse_settings
    from lerobot_umift.sim.tasks.base import task_class

    task_class(args.task)
    try:
        expert = make_expert(args.task, parse_settings(args.expert_setting), seed=args.seed)
    except ExpertSettingError as error:
        print(f"umift sim-expert: {error}", file=sys.stderr)
        return 2
    env = gym.make(
        f"gym_umift/{args.task}",
        scenario=args.scenario,
        observation_height=args.image_size,
        observation_width=args.image_size,
        cameras=not args.no_cameras,
        scene=args.scene,
    )
    successes = 0
    start = time.perf_counter()
    video = Path(args.video) if args.video else None
    for episode in range(args.episodes):
        frames: list[np.ndarray] | None = [] if (video is not None and episode == 0) else None
        info = run_episode(env, expert, seed=args.seed + episode, frames=frames)
        successes += bool(info["is_success"])
        print(
            f"episode {episode:3d} seed {args.seed + episode:4d}: {'success' if info['is_success'] else 'failure':7s} "
            f"steps {info['steps']:3d}  {_summary(info)}  {info.get('failure') or ''}"
        )
        if frames:
            write_mp4(video, frames, env.metadata.get("render_fps", 10))
            import cv2

            still = video.with_suffix(".png")  # a frame mid-wipe, for the README
            cv2.imwrite(str(still), np.ascontiguousarray(frames[int(0.85 * (len(frames) - 1))][..., ::-1]))
            print(f"wrote {video} ({len(frames)} frames) and {still}")
    env.close()
    elapsed = time.perf_counter() - start
    print(f"{args.task} [{args.scenario or 'normal'}]: success {successes}/{args.episodes} = {100.0 * successes / args.episodes:.0f} % ({elapsed:.1f} s)")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``umift sim-expert``."""
    from lerobot_umift.sim.experts.settings import add_expert_setting_argument

    parser = subparsers.add_parser("sim-expert", help="roll the scripted expert on a simulated task, print its success rate, write an mp4")
    parser.add_argument("--task", default="WhiteboardWipe-v0", help="task name (gym_umift/<task>)")
    parser.add_argument("--scenario", default=None, help="scenario (default: the task's first, normal)")
    parser.add_argument("--episodes", type=int, default=20, help="number of episodes (seeds seed..seed+N-1)")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--video", default="outputs/sim_expert.mp4", help="mp4 of the first episode, plus a .png still ('' to skip)")
    parser.add_argument("--image-size", type=int, default=96, help="wrist camera size of the observations")
    parser.add_argument("--no-cameras", action="store_true", help="skip observation rendering (faster)")
    parser.add_argument("--scene", default="lab", help="surroundings: lab, wild_00 .. wild_14, wild_test")
    add_expert_setting_argument(parser)
    parser.set_defaults(func=run)
