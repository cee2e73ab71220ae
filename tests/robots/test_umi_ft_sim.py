"""The deployed robot type ``umi_ft`` on the MuJoCo backend, driven by the scripted wiping expert."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_robot_umift import UmiFt, UmiFtConfig
from lerobot_umift.control.safety import SafetyThresholdExceeded
from lerobot_umift.features import ACP_ACTION_NAMES, STATE_NAMES
from lerobot_umift.geometry import pose9_to_matrix
from lerobot_umift.sim.experts import WipeExpert


@pytest.fixture()
def robot():
    robot = UmiFt(UmiFtConfig(image_height=32, image_width=32, seed=3))
    robot.connect()
    yield robot
    robot.disconnect()


def vertical_contact_force_n(robot: UmiFt, observation: dict) -> tuple[float, float]:
    """(world z of the TCP, world z force the fingers feel at the TCP)."""
    state = np.array([observation[name] for name in STATE_NAMES])
    world_T_tcp = pose9_to_matrix(state[:9])
    wrench_tcp = robot.arm.loop.config.geometry.wrench_tcp(state[10:16], state[16:22], state[9])
    return float(world_T_tcp[2, 3]), float((world_T_tcp[:3, :3] @ wrench_tcp[:3])[2])


def test_expert_wipes_through_the_robot_and_contact_force_follows_the_stiffness(robot):
    expert = WipeExpert(seed=3)
    expert.reset(robot.env)
    force_errors = []
    for _ in range(200):
        action = expert.act(None)
        executed = robot.send_action(dict(zip(ACP_ACTION_NAMES, action.tolist())))
        assert np.allclose([executed[name] for name in ACP_ACTION_NAMES], action)
        observation = robot.get_observation()
        assert observation["wrench_window"].shape == (32, 12)
        if expert.phase == "stroke":
            z, force_z = vertical_contact_force_n(robot, observation)
            k = action[18]
            virtual_z = pose9_to_matrix(action[9:18])[2, 3]
            force_errors.append(abs(force_z - k * (z - virtual_z)) / (k * (z - virtual_z)))
        if robot.env.task_impl.evaluate(robot.env.sim).is_success:
            break
    assert robot.env.task_impl.evaluate(robot.env.sim).is_success
    assert len(force_errors) >= 5
    # Steady pressing: the board pushes back with what the virtual spring asks, k * (z - z_virtual).
    assert np.median(force_errors) < 0.10
    timing = robot.arm.timing()
    assert timing["control_rate_hz"] == pytest.approx(500.0, rel=0.05)


def test_pushing_past_the_threshold_stops_within_one_tick_and_is_reported(robot):
    observation = robot.get_observation()
    pose = list(np.array([observation[name] for name in STATE_NAMES[:9]]))
    hold = dict(zip(ACP_ACTION_NAMES, pose + pose + [3000.0, observation["gripper.width_m"], 0.0]))
    robot.send_action(hold)
    sim = robot.env.sim
    pad = sim.model.body("left_pad").id
    # Someone pushes the left fingertip sideways with 40 N (over the 20 N limit of the non-grasp axes).
    sim.data.xfrc_applied[pad, :3] = [40.0, 0.0, 0.0]
    with pytest.raises(SafetyThresholdExceeded, match="safety limit"):
        for _ in range(10):
            robot.send_action(hold)
    event = robot.arm.loop.stopped_by
    stop_report = robot.arm.runner.latest()
    dt = robot.arm.loop.config.admittance.dt_s
    assert event.finger == "left" and abs(event.value) > event.limit
    # The sample that crossed the limit was acted on in the tick that read it.
    assert stop_report.stopped and stop_report.time_s - event.time_s <= 1.5 * dt
    held = robot.env.backend.tcp_pose()[:3, 3].copy()
    sim.data.xfrc_applied[pad, :3] = 0.0
    with pytest.raises(SafetyThresholdExceeded):
        robot.send_action(hold)
    # The loop keeps holding while stopped: 0.2 s of sim time later the arm is where it stopped.
    reports = [robot.arm.loop.tick() for _ in range(100)]
    assert all(report.stopped for report in reports)
    assert np.allclose(robot.env.backend.tcp_pose()[:3, 3], held, atol=2e-3)


def test_bad_config_names_the_fix():
    with pytest.raises(ValueError, match="ur_host"):
        UmiFtConfig(backend="real")
    with pytest.raises(ValueError, match="backend must be one of"):
        UmiFtConfig(backend="gazebo")
    with pytest.raises(ValueError, match="grasp_axis_limit_n must be 0 .* got -5"):
        UmiFtConfig(grasp_axis_limit_n=-5.0)  # was silently the default limit
    with pytest.raises(ValueError, match="other_force_limit_n must be 0 .* got nan"):
        UmiFtConfig(other_force_limit_n=float("nan"))
    with pytest.raises(ValueError, match="pad_to_sensor_m is for backend=real"):
        UmiFtConfig(pad_to_sensor_m=0.01)


def test_the_real_arm_loop_takes_the_sensor_offset_and_limits_from_the_config():
    from lerobot_umift.control.fingers import FingerGeometry

    robot = UmiFt(UmiFtConfig(backend="real", ur_host="127.0.0.1", pad_to_sensor_m=0.012, grasp_axis_limit_n=30.0))
    config = robot.real_loop_config()
    left = config.geometry.left.tcp_T_sensor(0.04)[:3, 3]
    np.testing.assert_allclose(left, [0.0, 0.012 + 0.02, 0.0])  # 12 mm behind the left pad, which is at +w/2
    assert config.safety.grasp_axis_limit_n == 30.0 and config.safety.other_force_limit_n == 20.0
    # the offset moves where a finger's wrench acts on the arm: a 5 N shear on the left pad gives 0.06 N·m more
    shear = np.array([5.0, 0, 0, 0, 0, 0])
    moment = config.geometry.wrench_tcp(shear, np.zeros(6), 0.04)[3:]
    default = FingerGeometry().wrench_tcp(shear, np.zeros(6), 0.04)[3:]
    assert np.isclose(np.linalg.norm(moment - default), 5.0 * 0.012)


def test_the_real_arm_loop_moves_no_faster_than_the_arm_steps():
    from lerobot_umift.hardware.ur5e import UR5eConfig

    config = UmiFt(UmiFtConfig(backend="real", ur_host="127.0.0.1")).real_loop_config()
    arm = UR5eConfig(host="127.0.0.1")
    assert config.admittance.max_linear_speed_m_s == arm.max_tcp_speed_m_s
    assert config.admittance.max_angular_speed_rad_s == arm.max_tcp_angular_speed_rad_s
