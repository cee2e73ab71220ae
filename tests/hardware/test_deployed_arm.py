"""The deployed arm (CompliantArm, the ``umi_ft`` robot) on the real backend over the fakes: failures
at connect and at disconnect still release the RTDE link, the gripper and the phone receiver."""

from __future__ import annotations

import socket
import time

import pytest
from lerobot.utils.errors import DeviceAlreadyConnectedError

from lerobot_robot_umift import UmiFt, UmiFtConfig
from lerobot_umift.deploy.arm import CompliantArm
from lerobot_umift.hardware import UR5eError
from lerobot_umift.hardware.fake_wsg50 import FakeWSG50Server

from . import test_real_backend
from .fake_rtde import FakeUR
from .test_real_backend import TCP, SteadyWrenches

rig = test_real_backend.rig  # the same fake UR5e + WSG50 rig fixture


def assert_released(backend, robot: FakeUR, gripper_server: FakeWSG50Server, wrenches: SteadyWrenches) -> None:
    assert not backend.connected and not backend.arm.connected
    assert robot.named("stopScript") and robot.named("control.disconnect") and robot.named("receive.disconnect")
    assert not backend.gripper.client.connected and gripper_server.announced_disconnect
    assert not wrenches.connected


def test_a_loop_that_cannot_start_releases_the_backend_it_connected(rig):
    backend, robot, gripper_server, wrenches = rig
    robot.q = [0.0] * 5  # the first state read (the loop's start) fails; connect itself does not read joints
    arm = CompliantArm(backend, None, runner_mode="thread")
    with pytest.raises(UR5eError, match="getActualQ returned"):
        arm.connect()
    assert not arm.connected
    assert_released(backend, robot, gripper_server, wrenches)


def test_a_failing_hold_at_disconnect_still_releases_everything(rig):
    backend, robot, gripper_server, wrenches = rig
    arm = CompliantArm(backend, None, runner_mode="thread")
    arm.connect()
    time.sleep(0.05)
    robot.servo_stop_error = "RTDE: connection lost"
    with pytest.raises(RuntimeError, match="connection lost"):
        arm.disconnect()
    assert not arm.connected
    assert_released(backend, robot, gripper_server, wrenches)
    arm.disconnect()  # already released: nothing more to do


def test_a_connected_arm_refuses_a_second_connect(rig):
    backend, robot, *_ = rig
    arm = CompliantArm(backend, None, runner_mode="thread")
    arm.connect()
    try:
        with pytest.raises(RuntimeError, match="already connected"):
            arm.connect()
        assert len(robot.named("RTDEControlInterface")) == 1 and arm.runner.error is None
    finally:
        arm.disconnect()


def real_umi_ft(backend) -> UmiFt:
    """The umi_ft robot with its arm on the fakes (the parts _connect_real would build from the real SDKs)."""
    robot = UmiFt(UmiFtConfig(backend="real", ur_host="10.0.0.2", tcp_offset=list(TCP)))
    robot.arm = CompliantArm(backend, None, robot.real_loop_config(), robot._arm_config(), runner_mode="thread")
    robot.arm.connect()
    return robot


def test_umi_ft_refuses_a_second_connect_while_its_loop_runs(rig):
    backend, robot_sdk, *_ = rig
    robot = real_umi_ft(backend)
    try:
        with pytest.raises(DeviceAlreadyConnectedError, match="already connected"):
            robot.connect()
        assert robot.is_connected and len(robot_sdk.named("RTDEControlInterface")) == 1
    finally:
        robot.disconnect()


def test_umi_ft_disconnect_stops_the_phone_receiver_even_if_the_hold_fails(rig):
    from lerobot_umift.deploy.phone_camera import PhoneWristCamera
    from lerobot_umift.sensors.iphone import PhoneReceiverConfig

    backend, robot_sdk, gripper_server, wrenches = rig
    robot = real_umi_ft(backend)
    phone = PhoneWristCamera(PhoneReceiverConfig(port=0), 32, 32)
    phone.receiver.start()
    robot._phone = phone
    port = phone.receiver.port
    robot_sdk.servo_stop_error = "RTDE: connection lost"
    with pytest.raises(RuntimeError, match="connection lost"):
        robot.disconnect()
    assert robot.arm is None and not robot.is_connected
    assert_released(backend, robot_sdk, gripper_server, wrenches)
    with pytest.raises(ConnectionRefusedError), socket.create_connection(("127.0.0.1", port), timeout=1.0):
        pass


def test_umi_ft_passes_its_workspace_box_and_gripper_force_limit_to_the_arm():
    config = UmiFtConfig(
        backend="real",
        ur_host="10.0.0.2",
        tcp_offset=list(TCP),
        workspace_min_m=[0.2, -0.3, 0.05],
        workspace_max_m=[0.7, 0.3, 0.5],
        gripper_force_limit_n=15.0,
    )
    robot = UmiFt(config)
    backend_config = robot.real_backend_config()
    assert backend_config.arm.workspace_min_m == (0.2, -0.3, 0.05) and backend_config.arm.workspace_max_m == (
        0.7,
        0.3,
        0.5,
    )
    assert robot._arm_config().workspace.min_m == (0.2, -0.3, 0.05) and robot._arm_config().workspace.max_m == (
        0.7,
        0.3,
        0.5,
    )
    assert backend_config.gripper_force_limit_n == 15.0
    default = UmiFt(UmiFtConfig(backend="real", ur_host="10.0.0.2", tcp_offset=list(TCP)))
    assert default.real_backend_config().arm.workspace_max_m == (0.85, 0.85, 0.85)
    assert (
        default.real_backend_config().gripper_force_limit_n
        == 20.0
        < default.real_loop_config().safety.grasp_axis_limit_n
    )


def test_umi_ft_gives_the_phone_camera_its_clock_offset_and_stale_limit():
    config = UmiFtConfig(
        backend="real", ur_host="10.0.0.2", tcp_offset=list(TCP), phone_port=0, phone_clock_offset_s=1.5, phone_stale_after_s=0.8
    )
    camera = UmiFt(config).phone_camera()
    assert camera.receiver.config.phone_clock_offset_s == 1.5 and camera.stale_after_s == 0.8
    with pytest.raises(ValueError, match="phone_stale_after_s must be positive"):
        UmiFtConfig(backend="real", ur_host="10.0.0.2", phone_stale_after_s=0.0)
