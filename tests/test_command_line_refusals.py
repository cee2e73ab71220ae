"""A refused flag reaches the user of each command line with the message that names it.

LeRobot keeps the policy, robot and teleoperator configs in Optional fields, whose draccus decoding
replaced the config's message by "Couldn't instantiate class X": these run the real commands.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


def run(command: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / command[0]), *command[1:]], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.mark.parametrize(
    ("command", "message"),
    [
        (
            ["lerobot-train", "--policy.type=acp_umift", "--policy.n_action_steps=30", "--policy.push_to_hub=false",
             "--dataset.repo_id=local/none", "--dataset.root=none"],
            "lower --policy.n_action_steps or raise --policy.horizon",
        ),
        (
            ["umift", "deploy", "--robot.type=umi_ft", "--robot.backend=real", "--policy.path=none"],
            "needs --robot.ur_host=<UR5e IP address>",
        ),
        (
            ["umift", "deploy", "--robot.type=umi_ft", "--policy.path=outputs/train/checkpoints/lats/pretrained_model"],
            "is not a policy folder (no config.json): pass the pretrained_model folder lerobot-train wrote",
        ),
        (
            ["lerobot-record", "--robot.type=umi_ft_handheld", "--robot.session=none", "--teleop.type=umi_ft_handheld",
             "--teleop.source=tape", "--dataset.repo_id=local/none", "--dataset.single_task=wipe"],
            "source must be one of ('replay', 'live'), got 'tape'",
        ),
    ],
    ids=["lerobot-train --policy", "umift deploy --robot", "umift deploy --policy.path", "lerobot-record --teleop"],
)
def test_a_refused_config_flag_is_named_on_the_command_line(command, message, tmp_path, hf_home):
    result = run(command, tmp_path)
    assert result.returncode != 0
    assert message in result.stderr, result.stderr[-2000:]


def test_umift_deploy_refuses_a_robot_that_does_not_fit_the_policy(tmp_path, hf_home, tiny_policy_dir, tiny_policy_image):
    """Before connecting: a camera size other than the training images', and position mode for a 21-D policy."""
    deploy = ["umift", "deploy", "--robot.type=umi_ft", "--robot.backend=sim", f"--policy.path={tiny_policy_dir}", "--duration=0.2"]
    wrong_size = run(deploy, tmp_path)  # the robot's 224 px default
    assert wrong_size.returncode == 2
    assert f"--robot.image_height={tiny_policy_image} --robot.image_width={tiny_policy_image}" in wrong_size.stderr
    size = [f"--robot.image_height={tiny_policy_image}", f"--robot.image_width={tiny_policy_image}"]
    position = run([*deploy, *size, "--robot.action_mode=position"], tmp_path)
    assert position.returncode == 2
    assert "21-D action" in position.stderr and "pass --robot.action_mode=acp" in position.stderr
    assert "deployed" not in position.stdout  # refused before the first action


def test_a_robot_rate_other_than_the_training_frames_is_refused(tiny_policy_dir, tiny_policy_image):
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot_robot_umift import UmiFtConfig
    from lerobot_robot_umift.deploy import PolicyRobotMismatch, check_policy_fits_robot

    policy = PreTrainedConfig.from_pretrained(tiny_policy_dir)
    policy.dataset_fps = 10.0  # lerobot-train writes the dataset's rate
    size = {"image_height": tiny_policy_image, "image_width": tiny_policy_image}
    check_policy_fits_robot(policy, UmiFtConfig(fps=10, **size))
    with pytest.raises(PolicyRobotMismatch, match=r"--robot.fps=20 would play each chunk 2 times as fast: pass --robot.fps=10"):
        check_policy_fits_robot(policy, UmiFtConfig(fps=20, **size))
    policy.dataset_fps = None  # a checkpoint written before the rate was recorded: not checked
    check_policy_fits_robot(policy, UmiFtConfig(fps=20, **size))


def test_a_dp_trained_on_the_position_action_is_deployed_in_acp_mode(tiny_policy_dir, tiny_policy_image):
    """select_action returns the 21-D action for every variant: a 10-D-trained DP runs with action_mode=acp."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot_robot_umift import UmiFtConfig
    from lerobot_robot_umift.deploy import PolicyRobotMismatch, check_policy_fits_robot

    policy = PreTrainedConfig.from_pretrained(tiny_policy_dir)
    policy.variant = "dp"
    policy.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    size = {"image_height": tiny_policy_image, "image_width": tiny_policy_image}
    check_policy_fits_robot(policy, UmiFtConfig(action_mode="acp", **size))
    with pytest.raises(PolicyRobotMismatch, match="pass --robot.action_mode=acp"):
        check_policy_fits_robot(policy, UmiFtConfig(action_mode="position", **size))
