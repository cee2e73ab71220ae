"""Time one 500 Hz controller tick: finger-wrench fusion + safety check + admittance step.

Prints median and p99 in microseconds (target: median <= 50 us, p99 <= 100 us on a 2-core
machine; the tick budget is 2000 us). Also times the whole ComplianceLoop tick on the
point-mass backend, and one ramp update between policy steps. Figures only, no pass/fail.

    .venv/bin/python benchmarks/bench_control.py [--ticks 20000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lerobot_umift.control.point_mass_backend import PointMassBackend
from lerobot_umift.control.admittance import AdmittanceController
from lerobot_umift.control.fingers import FingerGeometry, WrenchFusion
from lerobot_umift.control.loop import ComplianceLoop
from lerobot_umift.control.plant import SpringWall
from lerobot_umift.control.safety import SafetyMonitor
from lerobot_umift.control.targets import action_to_targets, blend_targets
from lerobot_umift.geometry import make_transform, matrix_to_pose9


def percentiles_us(samples_s: list[float]) -> tuple[float, float]:
    """Median and p99 in microseconds."""
    values = np.asarray(samples_s) * 1e6
    return float(np.median(values)), float(np.percentile(values, 99))


def bench_tick(ticks: int) -> tuple[float, float]:
    """The controller tick alone, as the 500 Hz thread runs it."""
    fusion = WrenchFusion(FingerGeometry())
    safety = SafetyMonitor()
    controller = AdmittanceController()
    controller.reset(np.eye(4))
    reference = make_transform(translation=[0.0, 0.0, 0.0])
    virtual = make_transform(translation=[0.0, 0.0, -0.005])
    targets = action_to_targets(np.concatenate([matrix_to_pose9(reference), matrix_to_pose9(virtual), [800.0, 0.04, 5.0]]))
    rng = np.random.default_rng(0)
    lefts = rng.normal(0.0, 2.0, size=(ticks, 6))
    rights = rng.normal(0.0, 2.0, size=(ticks, 6))
    durations = []
    for i in range(ticks):
        start = time.perf_counter()
        safety.check(lefts[i], rights[i])
        wrench_tcp = fusion(lefts[i], rights[i], 0.04)
        command = controller.world_T_command
        wrench_world = np.concatenate([command[:3, :3] @ wrench_tcp[:3], command[:3, :3] @ wrench_tcp[3:]])
        controller.step(targets.world_T_virtual, targets.stiffness_world, wrench_world)
        durations.append(time.perf_counter() - start)
    return percentiles_us(durations[ticks // 10 :])


def bench_loop(ticks: int) -> tuple[float, float]:
    """A whole ComplianceLoop tick (backend reads, grasp loop every 17th tick) on the point-mass backend."""
    wall = SpringWall(normal=(0.0, 0.0, 1.0), surface_point_m=(0.0, 0.0, 0.0), stiffness_n_per_m=8000.0)
    backend = PointMassBackend(wall, make_transform(translation=[0.0, 0.0, 0.001]))
    loop = ComplianceLoop(backend)
    loop.start()
    virtual = make_transform(translation=[0.0, 0.0, -0.005])
    loop.set_targets(action_to_targets(np.concatenate([matrix_to_pose9(np.eye(4)), matrix_to_pose9(virtual), [800.0, 0.04, 5.0]])))
    durations = []
    for _ in range(ticks):
        start = time.perf_counter()
        loop.tick()
        durations.append(time.perf_counter() - start)
    return percentiles_us(durations[ticks // 10 :])


def bench_ramp_update(ticks: int) -> tuple[float, float]:
    """One ramp update between two policy steps (``blend_targets``: reference, stiffness and spring force as a pair),
    which the runner does every tick (the sim env every 5th) during a step."""
    reference = np.eye(4)
    start = action_to_targets(np.concatenate([matrix_to_pose9(reference), matrix_to_pose9(make_transform(translation=[0, 0, -0.04])), [200.0, 0.04, 5.0]]))
    end = action_to_targets(np.concatenate([matrix_to_pose9(make_transform(translation=[0.01, 0, 0])),
                                            matrix_to_pose9(make_transform(translation=[0.01, 0, -0.02])), [400.0, 0.04, 5.0]]))
    durations = []
    for i in range(ticks):
        alpha = (i % 50 + 1) / 50
        begin = time.perf_counter()
        blend_targets(start, end, alpha)
        durations.append(time.perf_counter() - begin)
    return percentiles_us(durations[ticks // 10 :])


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=20_000)
    args = parser.parse_args()
    median, p99 = bench_tick(args.ticks)
    print(f"controller tick (fusion + safety + admittance): median {median:.1f} us, p99 {p99:.1f} us "
          f"(target <= 50 / <= 100 us; budget 2000 us -> {2000 / median:.0f}x headroom at the median)")
    median, p99 = bench_loop(args.ticks)
    print(f"ComplianceLoop.tick on the point-mass backend:   median {median:.1f} us, p99 {p99:.1f} us")
    ramp_median, ramp_p99 = bench_ramp_update(args.ticks)
    print(f"ramp update between policy steps (blend_targets): median {ramp_median:.1f} us, p99 {ramp_p99:.1f} us "
          f"({ramp_median / median:.2f}x a loop tick)")


if __name__ == "__main__":
    main()
