"""ControlRunner in lockstep: an error inside a tick holds the arm and is raised again on the next call."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lerobot_umift.control.loop import ComplianceLoop
from lerobot_umift.control.point_mass_backend import PointMassBackend
from lerobot_umift.control.runner import ControlRunner
from lerobot_umift.control.targets import action_to_targets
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
