"""The 500 Hz control thread of ``umi_ft`` on the simulated backend, in wall-clock time.

Runs the robot with ``control_mode=thread`` (the loop paced by a rate limiter, physics stepped
inside each tick, as the real arm's loop would run) while a 10 Hz caller sends hold actions, and
prints the achieved rate and the lateness percentiles. Figures only.

    .venv/bin/python benchmarks/bench_control_loop.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import time

from lerobot_robot_umift import UmiFt, UmiFtConfig
from lerobot_umift.features import ACP_ACTION_NAMES, STATE_NAMES


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    robot = UmiFt(UmiFtConfig(control_mode="thread", image_height=32, image_width=32))
    robot.connect()
    try:
        observation = robot.get_observation()
        pose = [observation[name] for name in STATE_NAMES[:9]]
        hold = dict(zip(ACP_ACTION_NAMES, pose + pose + [3000.0, observation["gripper.width_m"], 0.0]))
        started = time.monotonic()
        while time.monotonic() - started < args.seconds:
            robot.send_action(hold)
            time.sleep(0.1)
        timing = robot.arm.timing()
    finally:
        robot.disconnect()
    print(f"control thread, sim backend, {args.seconds:.0f} s wall clock:")
    print(f"  achieved rate {timing['wall_rate_hz']:.1f} Hz (target 500), missed ticks {timing['wall_missed_ticks']:.0f}")
    print(f"  lateness p50 {1e6 * timing['wall_lateness_p50_s']:.0f} us, p99 {1e6 * timing['wall_lateness_p99_s']:.0f} us")
    print(f"  sim-clock rate {timing['control_rate_hz']:.1f} Hz")


if __name__ == "__main__":
    main()
