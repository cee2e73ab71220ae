"""``umi_ft`` config checks: the gripper force limit against the grasp-axis safety limit, the workspace box."""

from __future__ import annotations

import pytest

from lerobot_robot_umift import UmiFt, UmiFtConfig

REAL = {"backend": "real", "ur_host": "10.0.0.2"}


def test_default_gripper_force_limit_is_below_the_grasp_axis_safety_limit():
    from lerobot_umift.control.safety import SafetyConfig

    assert UmiFtConfig(**REAL).gripper_force_limit_n == 20.0 < SafetyConfig().grasp_axis_limit_n


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"gripper_force_limit_n": 80.0},
            r"--robot\.gripper_force_limit_n must be in \(0, 25\] N.*--robot\.grasp_axis_limit_n",
        ),
        ({"gripper_force_limit_n": 30.0, "grasp_axis_limit_n": 28.0}, r"gripper_force_limit_n must be in \(0, 28\] N"),
        ({"gripper_force_limit_n": 0.0}, "gripper_force_limit_n must be in"),
        ({"gripper_force_limit_n": float("nan")}, "gripper_force_limit_n must be in"),
        (
            {"workspace_min_m": [0.0, 0.0, 0.5], "workspace_max_m": [0.5, 0.5, 0.5]},
            r"--robot\.workspace_min_m .* must be below",
        ),
        ({"workspace_min_m": [0.0, 0.0]}, r"--robot\.workspace_min_m must be 3 finite numbers"),
        ({"workspace_max_m": [0.5, float("inf"), 0.5]}, r"--robot\.workspace_max_m must be 3 finite numbers"),
    ],
)
def test_bad_values_are_refused_naming_the_flag(overrides, message):
    with pytest.raises(ValueError, match=message):
        UmiFtConfig(**REAL, **overrides)


def test_a_raised_grasp_axis_limit_allows_a_matching_force_limit():
    config = UmiFtConfig(**REAL, grasp_axis_limit_n=50.0, gripper_force_limit_n=40.0)
    assert config.gripper_force_limit_n == 40.0
    robot = UmiFt(config)  # what the deployed loop stops at is the limit the config was checked against
    assert robot.real_backend_config().gripper_force_limit_n == 40.0
    assert robot.real_loop_config().safety.grasp_axis_limit_n == 50.0
