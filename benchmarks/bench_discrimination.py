"""Skewering and bulb insertion: expert success per scenario and per scene; the discrimination rates of all three tasks; wall time.

Prints only (never asserts). Run: ``.venv/bin/python benchmarks/bench_discrimination.py [--episodes 20]``.
The discrimination rows are the same as ``umift sim-discrimination``.
"""

from __future__ import annotations

import argparse
import logging
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import lerobot_umift.sim  # noqa: E402,F401 - selects MUJOCO_GL first
from lerobot_umift.sim.discrimination import Rates, bulb_rates, skewer_rates, wipe_rates  # noqa: E402
from lerobot_umift.sim.env import UmiftEnv  # noqa: E402
from lerobot_umift.sim.experts import EXPERTS, run_episode  # noqa: E402
from lerobot_umift.sim.tasks import TASKS  # noqa: E402


def expert_rates(task: str, scenario: str, scene: str, seeds) -> tuple[Rates, float]:
    """Expert success on one scenario/scene and the wall seconds per env step."""
    env = UmiftEnv(task, scenario=scenario, scene=scene, cameras=False)
    rates = Rates(f"{scenario} / {scene}")
    steps = 0
    start = time.perf_counter()
    for seed in seeds:
        info = run_episode(env, EXPERTS[task](seed=seed), seed=seed)
        steps += info["steps"]
        rates.add(info)
    env.close()
    return rates, (time.perf_counter() - start) / max(steps, 1)


def main() -> None:
    """Print the tables."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=20, help="seeds per row")
    args = parser.parse_args()
    logging.getLogger("lerobot_umift.control.loop").setLevel(logging.CRITICAL)  # the stiff runs trip the limit on purpose
    seeds = range(args.episodes)
    for task in ("SkewerZucchini-v0", "BulbInsertion-v0"):
        print(f"{task}: expert success ({args.episodes} seeds each)")
        for scenario in TASKS[task].scenarios:
            rates, per_step = expert_rates(task, scenario, "lab", seeds)
            print(f"{rates.line()}   {1000 * per_step:.1f} ms/step")
        rates, per_step = expert_rates(task, "normal", "wild_test", seeds)
        print(f"{rates.line()}   {1000 * per_step:.1f} ms/step")
    print("discrimination (normal):")
    for rates in (*skewer_rates(seeds), *bulb_rates(seeds), *wipe_rates(seeds)):
        print(rates.line())


if __name__ == "__main__":
    main()
