"""Action -> targets, and the compliance loop on the point-mass backend."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_umift.backends.interface import RobotBackend
from lerobot_umift.control.point_mass_backend import PointMassBackend
from lerobot_umift.control.loop import ComplianceLoop, ComplianceLoopConfig
from lerobot_umift.control.plant import SpringWall
from lerobot_umift.control.targets import InvalidActionError, action_to_targets, position_action_to_targets
from lerobot_umift.geometry import exp_so3, make_transform, matrix_to_pose9


def acp_action(reference, virtual, k, width=0.05, force=0.0):
    return np.concatenate([matrix_to_pose9(reference), matrix_to_pose9(virtual), [k, width, force]])


def test_action_to_targets_puts_the_compliant_axis_towards_the_virtual_target():
    world_T_reference = make_transform(exp_so3([0.0, 0.0, np.pi / 2]), [0.3, 0.0, 0.2])
    world_T_virtual = world_T_reference.copy()
    world_T_virtual[:3, 3] += [0.0, 0.0, -0.01]  # 1 cm below, in world
    targets = action_to_targets(acp_action(world_T_reference, world_T_virtual, 400.0, 0.03, 12.0))
    down = np.array([0.0, 0.0, -1.0])
    assert np.allclose(targets.stiffness_world[:3, :3] @ down, 400.0 * down)
    assert np.allclose(targets.world_T_virtual, world_T_virtual)
    assert targets.gripper_width_m == 0.03 and targets.grasp_force_n == 12.0


def test_action_validation():
    good = acp_action(np.eye(4), np.eye(4), 1000.0)
    with pytest.raises(InvalidActionError, match="21 values"):
        action_to_targets(good[:20])
    bad = good.copy()
    bad[4] = np.nan
    with pytest.raises(InvalidActionError, match="indices \\[4\\]"):
        action_to_targets(bad)
    high = good.copy()
    high[18] = 9000.0
    with pytest.raises(InvalidActionError, match="outside"):
        action_to_targets(high)
    clamped = action_to_targets(high, clamp_stiffness=True)
    assert clamped.stiffness_clamped
    assert np.isclose(np.linalg.eigvalsh(clamped.stiffness_world[:3, :3]).min(), 3000.0)
    degenerate = good.copy()
    degenerate[3:9] = 0.0
    with pytest.raises(InvalidActionError, match="reference pose"):
        action_to_targets(degenerate)


def test_position_action_is_stiff_tracking():
    targets = position_action_to_targets(np.concatenate([matrix_to_pose9(np.eye(4)), [0.02]]))
    assert np.allclose(np.diag(targets.stiffness_world), [5000] * 3 + [100] * 3)
    assert targets.grasp_force_n == 0.0 and targets.gripper_width_m == 0.02


def run_loop(backend, loop, seconds):
    reports = []
    for _ in range(int(round(seconds / backend.control_period_s))):
        reports.append(loop.tick())
    return reports


def test_loop_pushes_into_a_wall_with_the_commanded_stiffness():
    wall = SpringWall(normal=(0.0, 0.0, 1.0), surface_point_m=(0.0, 0.0, 0.0), stiffness_n_per_m=8000.0)
    start = make_transform(translation=[0.0, 0.0, 0.001])
    backend = PointMassBackend(wall, start)
    assert isinstance(backend, RobotBackend)
    loop = ComplianceLoop(backend)
    loop.start()
    reference = make_transform(translation=[0.0, 0.0, 0.0])
    virtual = make_transform(translation=[0.0, 0.0, -0.01])
    loop.set_targets(action_to_targets(acp_action(reference, virtual, 500.0, 0.05, 0.0)))
    run_loop(backend, loop, 3.0)
    z = backend.plant.world_T_body[2, 3]
    contact_force = -wall.stiffness_n_per_m * z
    assert np.isclose(contact_force, 500.0 * (z - (-0.01)), rtol=0.05)
    assert np.isclose(loop.timing.achieved_rate_hz, 500.0, rtol=1e-6)


def test_loop_stops_within_one_tick_when_a_threshold_is_crossed():
    backend = PointMassBackend(None, np.eye(4))
    loop = ComplianceLoop(backend)
    loop.start()
    loop.set_targets(action_to_targets(acp_action(np.eye(4), make_transform(translation=[0.1, 0, 0]), 3000.0)))
    run_loop(backend, loop, 0.1)
    moving_pose = backend.plant.world_T_body.copy()
    assert moving_pose[0, 3] > 0.01
    backend.extra_wrench_tcp = np.array([30.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # 30 N along the left sensor's x: over 20 N
    report = loop.tick()
    assert report.stopped and report.safety_event is not None and report.safety_event.finger == "left"
    assert backend.held
    held_pose = backend.plant.world_T_body.copy()
    backend.extra_wrench_tcp = np.zeros(6)
    reports = run_loop(backend, loop, 0.1)
    assert all(r.stopped for r in reports)
    assert np.array_equal(backend.plant.world_T_body, held_pose)
    assert loop.stopped_by.axis == "fx"


def test_loop_stops_on_a_stale_sensor():
    backend = PointMassBackend(None, np.eye(4))
    loop = ComplianceLoop(backend, ComplianceLoopConfig(stale_wrench_timeout_s=0.02))
    loop.start()
    run_loop(backend, loop, 0.05)
    backend.sensor_silent = True
    reports = run_loop(backend, loop, 0.05)
    stopped_at = next(i for i, r in enumerate(reports) if r.stopped)
    # 20 ms at 2 ms per tick: the 11th silent tick is the first beyond the timeout.
    assert stopped_at <= 11
    assert "stale" in loop.stopped_by.describe()


def test_loop_grasp_force_regulation_closes_on_a_squeeze_deficit():
    backend = PointMassBackend(None, np.eye(4), gripper_width_m=0.05)
    loop = ComplianceLoop(backend)
    loop.start()
    loop.set_targets(action_to_targets(acp_action(np.eye(4), np.eye(4), 3000.0, width=0.05, force=10.0)))
    run_loop(backend, loop, 0.5)
    # No object: the force term keeps closing until the width error balances it (Kp * dw = Kf * 10 N -> 6 mm).
    assert np.isclose(backend.gripper_width_m, 0.05 - 0.006, atol=5e-4)
