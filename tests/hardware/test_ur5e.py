"""UR5e arm against a fake of the ur_rtde SDK: exactly which commands and values would be sent."""

from __future__ import annotations

import importlib.util
import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lerobot_umift.geometry import exp_so3, make_transform, rot_x, rot_z
from lerobot_umift.hardware import UR5eError
from lerobot_umift.hardware.ur5e import UR5eArm, UR5eConfig, limit_step
from lerobot_umift.hardware.ur_pose import transform_from_ur_pose, ur_pose_from_transform

from .fake_rtde import FakeUR

TCP = (0.0, 0.0, 0.21, 0.0, 0.0, 0.0)


def connected_arm(robot: FakeUR, **overrides) -> UR5eArm:
    config = UR5eConfig(host="10.0.0.2", tcp_offset=TCP, **overrides)
    arm = UR5eArm(config, robot.control_factory, robot.receive_factory)
    arm.connect()
    return arm


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3), st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_ur_pose_round_trip(rotvec, position):
    transform = make_transform(exp_so3(np.array(rotvec)), np.array(position))
    again = transform_from_ur_pose(ur_pose_from_transform(transform))
    np.testing.assert_allclose(again, transform, atol=1e-9)


def test_rotation_vector_stays_continuous_through_180_degrees():
    previous = np.array([0.0, 0.0, np.pi - 0.01])
    just_past = make_transform(rot_z(np.pi + 0.01))
    pose = ur_pose_from_transform(just_past, previous)
    assert np.linalg.norm(pose[3:] - previous) < 0.03  # not the jump to -(pi - 0.01)
    np.testing.assert_allclose(transform_from_ur_pose(pose), just_past, atol=1e-9)


def test_connect_opens_both_interfaces_at_500hz_and_sets_the_tcp():
    robot = FakeUR()
    arm = connected_arm(robot)
    assert robot.named("RTDEReceiveInterface") == [("RTDEReceiveInterface", "10.0.0.2", 500.0)]
    assert robot.named("RTDEControlInterface") == [("RTDEControlInterface", "10.0.0.2", 500.0)]
    assert robot.named("setTcp") == [("setTcp", list(TCP))]
    np.testing.assert_allclose(arm.read_tcp_pose(), transform_from_ur_pose(robot.tcp_pose))
    np.testing.assert_allclose(arm.read_joint_positions(), robot.q)


def test_servo_sends_servol_with_spec_parameters():
    robot = FakeUR()
    arm = connected_arm(robot)
    start = arm.read_tcp_pose()
    target = start.copy()
    target[:3, 3] += [0.0002, -0.0001, 0.0003]  # within one 2 ms step at 0.25 m/s
    arm.servo(target)
    (_, pose, speed, acceleration, time_s, lookahead, gain), = robot.named("servoL")
    np.testing.assert_allclose(pose[:3], target[:3, 3], atol=1e-12)
    np.testing.assert_allclose(transform_from_ur_pose(pose), target, atol=1e-9)
    assert (time_s, lookahead, gain) == (0.002, 0.1, 600.0)
    assert (speed, acceleration) == (0.5, 0.5)


def test_targets_outside_the_box_are_clipped_with_a_warning(caplog):
    robot = FakeUR(tcp_pose=[0.5, 0.0, 0.0505, 3.14159, 0.0, 0.0])
    arm = connected_arm(robot, workspace_min_m=(0.2, -0.3, 0.05), workspace_max_m=(0.6, 0.3, 0.5))
    target = arm.read_tcp_pose()
    target[2, 3] = -0.2  # into the table
    with caplog.at_level(logging.WARNING):
        sent = arm.servo(target)
    assert sent[2, 3] == pytest.approx(0.05)
    assert robot.named("servoL")[-1][1][2] == pytest.approx(0.05)
    assert arm.clipped_to_workspace == 1
    assert "outside the safe workspace" in caplog.text


def test_steps_are_limited_to_the_max_tcp_speeds():
    robot = FakeUR()
    arm = connected_arm(robot)
    start = arm.read_tcp_pose()
    far = start.copy()
    far[:3, 3] += [0.1, 0.0, 0.0]
    far[:3, :3] = start[:3, :3] @ rot_x(0.5)
    sent = arm.servo(far)
    assert np.linalg.norm(sent[:3, 3] - start[:3, 3]) == pytest.approx(0.25 * 0.002)
    angle = np.linalg.norm(ur_pose_from_transform(make_transform(start[:3, :3].T @ sent[:3, :3]))[3:])
    assert angle == pytest.approx(0.16 * 0.002)
    assert arm.speed_limited == 1


def test_limit_step_leaves_small_steps_alone():
    a = make_transform(rot_z(0.3), [0.1, 0.2, 0.3])
    b = make_transform(rot_z(0.3001), [0.1001, 0.2, 0.3])
    out, limited = limit_step(a, b, 0.01, 0.01)
    assert not limited
    np.testing.assert_allclose(out, b)


def test_hold_is_servostop_and_resumes_from_the_measured_pose():
    robot = FakeUR()
    arm = connected_arm(robot)
    arm.hold()
    assert robot.named("servoStop") == [("servoStop", 10.0)]
    robot.tcp_pose = [0.41, 0.0, 0.3, 3.14159, 0.0, 0.0]  # the arm coasted a centimetre
    arm.hold()
    target = arm.read_tcp_pose()
    sent = arm.servo(target)
    np.testing.assert_allclose(sent[:3, 3], [0.41, 0.0, 0.3])  # no step limit from a stale command


def test_protective_stop_refusal_is_raised():
    robot = FakeUR()
    arm = connected_arm(robot)
    robot.protective_stop = True
    with pytest.raises(UR5eError, match="refused servoL.*protective stop"):
        arm.servo(arm.read_tcp_pose())


def test_connection_failure_and_missing_config_name_the_fix():
    robot = FakeUR(refuse_connection=True)
    arm = UR5eArm(UR5eConfig(host="10.0.0.2", tcp_offset=TCP), robot.control_factory, robot.receive_factory)
    with pytest.raises(UR5eError, match="cannot connect to the UR5e at 10.0.0.2.*remote-control"):
        arm.connect()
    assert not arm.connected
    with pytest.raises(UR5eError, match="tcp_offset is not set"):
        UR5eArm(UR5eConfig(host="10.0.0.2"), robot.control_factory, robot.receive_factory).connect()
    with pytest.raises(UR5eError, match="host is empty"):
        UR5eArm(UR5eConfig(tcp_offset=TCP)).connect()
    with pytest.raises(UR5eError, match="not connected"):
        arm.servo(np.eye(4))


@pytest.mark.skipif(importlib.util.find_spec("rtde_control") is not None, reason="ur_rtde is installed here")
def test_missing_sdk_says_how_to_install_it():
    with pytest.raises(UR5eError, match=r"pip install 'lerobot_umift\[ur\]'"):
        UR5eArm(UR5eConfig(host="10.0.0.2", tcp_offset=TCP)).connect()


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="servo_lookahead_s"):
        UR5eConfig(servo_lookahead_s=0.5)
    with pytest.raises(ValueError, match="servo_gain"):
        UR5eConfig(servo_gain=50)
    with pytest.raises(ValueError, match="workspace_min_m"):
        UR5eConfig(workspace_min_m=(1.0, 0.0, 0.0), workspace_max_m=(0.5, 1.0, 1.0))
    with pytest.raises(ValueError, match="frequency_hz"):
        UR5eConfig(frequency_hz=1000.0)


def test_disconnect_stops_and_closes_everything_once():
    robot = FakeUR()
    arm = connected_arm(robot)
    arm.disconnect()
    arm.disconnect()
    names = [c[0] for c in robot.calls]
    assert names[-4:] == ["servoStop", "stopScript", "control.disconnect", "receive.disconnect"]
    assert names.count("stopScript") == 1


def _drive_admittance_through_the_arm(admittance_config, ticks: int = 400) -> tuple[UR5eArm, float]:
    """A stiff admittance pulled to a target 0.3 m and 1 rad away, each command sent to the arm;
    returns the arm and the largest distance between what the admittance commanded and what was sent."""
    from lerobot_umift.control.admittance import AdmittanceController
    from lerobot_umift.control.stiffness import rotate_stiffness, stiffness_matrix_tool

    arm = connected_arm(FakeUR())
    start = arm.read_tcp_pose()
    target = start.copy()
    target[:3, 3] += [0.3, 0.0, 0.0]
    target[:3, :3] = start[:3, :3] @ rot_z(1.0)
    stiffness = rotate_stiffness(target[:3, :3], stiffness_matrix_tool(2500.0, np.zeros(3)))
    controller = AdmittanceController(admittance_config)
    controller.reset(start)
    worst = 0.0
    for _ in range(ticks):
        command = controller.step(target, stiffness, np.zeros(6))
        sent = arm.servo(command)
        worst = max(worst, float(np.linalg.norm(sent[:3, 3] - command[:3, 3])))
    return arm, worst


def test_the_admittance_within_the_arm_limits_never_runs_ahead_of_the_arm():
    from lerobot_umift.control.admittance import AdmittanceConfig
    from lerobot_umift.hardware.ur5e import admittance_within_arm_limits

    arm_config = UR5eConfig(host="10.0.0.2", tcp_offset=TCP)
    # the UMI-FT defaults (1 m/s, 3 rad/s) outrun the arm's 0.25 m/s step limit: the virtual body drifts off
    _, drift = _drive_admittance_through_the_arm(AdmittanceConfig())
    assert drift > 0.05
    limited = admittance_within_arm_limits(AdmittanceConfig(), arm_config)
    assert (limited.max_linear_speed_m_s, limited.max_angular_speed_rad_s) == (0.25, 0.16)
    arm, drift = _drive_admittance_through_the_arm(limited)
    assert drift < 1e-9  # every command is sent as the admittance computed it
    assert arm.commands_sent == 400
    # a slower admittance is kept as it is: the limits are only ever lowered
    slow = AdmittanceConfig(max_linear_speed_m_s=0.1, max_angular_speed_rad_s=0.05)
    assert admittance_within_arm_limits(slow, arm_config) == slow
