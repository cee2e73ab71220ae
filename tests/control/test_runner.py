"""ControlRunner in lockstep: an error inside a tick holds the arm and is raised again on the next call; a ramp
between policy steps moves the reference, stiffness and spring force as one pair."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lerobot_umift.control.loop import ComplianceLoop
from lerobot_umift.control.plant import SpringWall
from lerobot_umift.control.point_mass_backend import PointMassBackend
from lerobot_umift.control.runner import ControlRunner
from lerobot_umift.control.targets import action_to_targets, blend_targets, spring_preload_n
from lerobot_umift.geometry import make_transform, matrix_to_pose9


def _targets(x_m: float):
    virtual = make_transform(translation=[x_m, 0.0, 0.0])
    return action_to_targets(np.concatenate([matrix_to_pose9(virtual), matrix_to_pose9(virtual), [3000.0, 0.05, 0.0]]))


def test_an_error_in_a_lockstep_tick_holds_the_arm_and_is_raised_again():
    backend = PointMassBackend(None, np.eye(4))
    runner = ControlRunner(ComplianceLoop(backend), "lockstep")
    runner.start()
    runner.submit(_targets(0.05))
    runner.advance(0.05)
    assert not backend.held and backend.plant.world_T_body[0, 3] > 0.001

    def crash():
        raise OSError("sensor driver crashed")

    backend.read_new_wrenches = crash  # a fault in the driver, mid-motion
    with pytest.raises(OSError, match="sensor driver crashed"):
        runner.advance(0.05)
    assert backend.held  # the arm stops where it is ...
    assert isinstance(runner.error, OSError)
    with pytest.raises(OSError, match="sensor driver crashed"):  # ... and the policy hears of it on its next call
        runner.submit(_targets(0.1))
    with pytest.raises(OSError, match="sensor driver crashed"):
        runner.advance(0.05)


def test_a_refused_grasp_input_stops_the_fingers_not_the_loop():
    backend = PointMassBackend(None, np.eye(4), gripper_width_m=0.05)
    loop = ComplianceLoop(backend)
    runner = ControlRunner(loop, "lockstep")
    runner.start()
    # Targets built by hand (not through action_to_targets, which refuses NaN) with no width to track.
    runner.submit(dataclasses.replace(_targets(0.0), gripper_width_m=float("nan")))
    backend.command_gripper_velocity(0.02)  # the fingers were opening
    width = backend.gripper_width_m
    runner.advance(0.1)
    assert loop.grasp.rejected_inputs >= 1
    assert abs(backend.gripper_width_m - width) < 1e-4  # commanded velocity 0: they stay where they were
    assert runner.error is None and not backend.held


def test_a_grasp_force_target_over_the_safety_limit_is_said_once(caplog):
    loop = ComplianceLoop(PointMassBackend(None, np.eye(4)))
    loop.start()
    with caplog.at_level("WARNING", logger="lerobot_umift.control.loop"):
        for force in (10.0, 30.0, 31.0, 12.0, 26.0):
            loop.set_targets(dataclasses.replace(_targets(0.0), grasp_force_n=force))
    warnings = [r.getMessage() for r in caplog.records if "grasp-axis safety limit" in r.getMessage()]
    assert len(warnings) == 2  # 30 N (then 31 N is the same stretch), and 26 N after 12 N
    assert warnings[0].startswith("grasp-force target 30.0 N is at or above the 25 N grasp-axis safety limit")


WALL_X_M = 0.05


def _press(k: float, offset_m: float):
    """An ACP action pressing the wall at x = 5 cm along +x with k * offset newtons."""
    reference = make_transform(translation=[WALL_X_M, 0.0, 0.3])
    virtual = make_transform(translation=[WALL_X_M + offset_m, 0.0, 0.3])
    return action_to_targets(np.concatenate([matrix_to_pose9(reference), matrix_to_pose9(virtual), [k, 0.05, 0.0]]))


@pytest.mark.parametrize(
    ("k", "offset_m", "asked_n"),
    [(400.0, 0.02, 8.0), (3000.0, 0.0, 0.0)],
    ids=["stiffer-same-force", "release-to-stiff"],
)
def test_a_ramped_step_never_pushes_harder_than_either_action_asks(k, offset_m, asked_n):
    """Holding 8 N on a wall at 200 N/m x 40 mm, one 10 Hz policy step to another (k, offset): moving the
    virtual target alone under the new stiffness pushed k_new / k_old times the old force (20 and 24.5 N,
    past the 20 N safety stop)."""
    wall = SpringWall(normal=(-1.0, 0.0, 0.0), surface_point_m=(WALL_X_M, 0.0, 0.0), stiffness_n_per_m=10_000.0)
    backend = PointMassBackend(wall, make_transform(translation=[WALL_X_M - 0.001, 0.0, 0.3]))
    runner = ControlRunner(ComplianceLoop(backend), "lockstep")
    runner.start()
    runner.submit(_press(200.0, 0.04), ramp_s=0.1)
    for _ in range(20):
        runner.advance(0.1)
    held_n = -backend.plant.wrench_world()[0]
    assert held_n == pytest.approx(8.0, abs=0.5)
    runner.submit(_press(k, offset_m), ramp_s=0.1)
    forces = []
    for _ in range(50):  # the ramp's 0.1 s, tick by tick
        runner.advance(0.002)
        forces.append(-backend.plant.wrench_world()[0])
    for _ in range(10):
        runner.advance(0.1)
    assert max(forces) <= max(held_n, asked_n) + 0.5
    assert -backend.plant.wrench_world()[0] == pytest.approx(asked_n, abs=0.5)


def test_blended_targets_pass_the_spring_force_linearly_and_end_on_the_new_action():
    start, end = _press(200.0, 0.04), _press(3000.0, 0.0)
    halfway = blend_targets(start, end, 0.5)
    np.testing.assert_allclose(spring_preload_n(halfway), 0.5 * (spring_preload_n(start) + spring_preload_n(end)), atol=1e-9)
    np.testing.assert_allclose(halfway.stiffness_world, 0.5 * (start.stiffness_world + end.stiffness_world))
    for alpha, expected in ((0.0, start), (1.0, end)):
        blended = blend_targets(start, end, alpha)
        np.testing.assert_allclose(blended.world_T_virtual, expected.world_T_virtual, atol=1e-12)
        np.testing.assert_allclose(blended.world_T_reference, expected.world_T_reference, atol=1e-12)
    with pytest.raises(ValueError, match="alpha must be in"):
        blend_targets(start, end, 1.5)


def test_a_restarted_runner_holds_where_it_is_instead_of_finishing_the_old_ramp():
    backend = PointMassBackend(None, make_transform(translation=[0.0, 0.0, 0.0]))
    runner = ControlRunner(ComplianceLoop(backend), "lockstep")
    runner.start()
    runner.submit(_targets(0.05), ramp_s=0.1)
    runner.advance(0.02)  # a fifth of the ramp
    runner.stop()
    runner.submit(_targets(0.04))  # submitted while stopped, never executed
    runner.start()
    start_x = backend.plant.world_T_body[0, 3]
    assert 0.0 < start_x < 0.05
    runner.advance(1.0)
    assert backend.plant.world_T_body[0, 3] == pytest.approx(start_x, abs=1e-3)
    assert len(runner.loop.wrench_history()[0]) == 500  # one sample a tick since the restart, none from before


def test_a_stretch_of_refused_admittance_inputs_is_logged_once_a_second_not_every_tick(caplog):
    """Targets the admittance refuses (a NaN virtual target past the action checks): the arm holds, and the log
    says so without 500 lines a second."""
    backend = PointMassBackend(None, make_transform(translation=[0.0, 0.0, 0.0]))
    loop = ComplianceLoop(backend)
    runner = ControlRunner(loop, "lockstep")
    runner.start()
    good = _targets(0.0)
    virtual = good.world_T_virtual.copy()
    virtual[0, 3] = np.nan
    runner.submit(dataclasses.replace(good, world_T_virtual=virtual))
    with caplog.at_level("WARNING", logger="lerobot_umift.control.loop"):
        runner.advance(2.4)  # 1200 ticks
        assert loop.refused_admittance_ticks == 1200
        runner.submit(good)
        runner.advance(0.01)
    refused = [r.getMessage() for r in caplog.records if "admittance input refused" in r.getMessage()]
    assert [m.split("(")[1].split(" ")[0] for m in refused] == ["1", "500", "1000"]
    assert any("accepted again after 1200 refused ticks" in r.getMessage() for r in caplog.records)
    assert loop.refused_admittance_ticks == 0
    assert backend.plant.world_T_body[0, 3] == pytest.approx(0.0, abs=1e-6)  # held throughout
