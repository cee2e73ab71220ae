"""``umift deploy``: run a trained policy on ``umi_ft`` (sim or real), LeRobot-style flags.

Why not ``lerobot-rollout`` (SPEC 8): it forwards only float features named ``*.pos`` / ``*.vel``
plus cameras, so the 22-D UMI-FT state and the (32, 12) force window never reach the policy, and
it hands depth over raw (metres) while training saw the dataset's unit (mm). This command keeps
LeRobot's policy loading, processors and flags (``--robot.*``, ``--policy.path``) and builds the
policy inputs with :func:`lerobot_umift.deploy.observation.policy_inputs`, the same layout the
dataset and the sim env give.

    umift deploy --robot.type=umi_ft --robot.backend=sim --robot.task=WhiteboardWipe-v0 \
        --policy.path=outputs/train/acp/checkpoints/last/pretrained_model --duration=20
"""

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.robots.config import RobotConfig

logger = logging.getLogger(__name__)


def looks_local(policy_path: str) -> bool:
    """A ``--policy.path`` meant as a folder here (it exists, or is written as a path), not a Hub repo id."""
    path = Path(policy_path)
    return path.exists() or path.is_absolute() or policy_path.startswith(".") or policy_path.count("/") > 1


@dataclass
class DeployConfig:
    """``umift deploy`` flags.

    Args:
        robot: ``--robot.type=umi_ft`` and its options.
        policy: ``--policy.path=<checkpoint>/pretrained_model``.
        duration: seconds of policy time to run (sim time in lockstep).
        device: torch device for the policy.
        task: language task passed to the policy.
    """

    robot: RobotConfig | None = None
    policy: PreTrainedConfig | None = None
    duration: float = 10.0
    device: str = "cpu"
    task: str = ""

    def __post_init__(self) -> None:
        if self.robot is None:
            raise ValueError("--robot.type=umi_ft is required")
        policy_path = parser.get_path_arg("policy")
        if policy_path and looks_local(policy_path):
            from lerobot_umift.evaluation.rollout import check_policy_folder

            check_policy_folder(policy_path)
        if policy_path:
            overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=overrides)
            self.policy.pretrained_path = policy_path
        if self.policy is None:
            raise ValueError("--policy.path=<checkpoint>/pretrained_model is required")
        self.policy.device = self.device

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


@dataclass
class DeployReport:
    """What a deployment did."""

    steps: int
    policy_seconds: float
    wall_seconds: float
    rejected_actions: int
    clipped_targets: int
    stopped_by: str
    timing: dict


class PolicyRobotMismatch(ValueError):
    """The checkpoint and the ``--robot.*`` flags disagree on what flows between them."""


def check_policy_fits_robot(policy_config, robot_config) -> None:
    """Refuse a checkpoint whose action or camera size the robot's flags do not match, before connecting.

    The policy resizes any image it gets and the robot would take the first numbers of a longer action,
    so neither mismatch fails by itself: the arm would act on the wrong numbers (an ACP action's virtual
    x sent as the gripper width in position mode) or the policy on a view it was not trained on.
    """
    from lerobot_umift.features import ACP_ACTION_DIM, POSITION_ACTION_DIM, RGB_KEY

    action = policy_config.output_features.get("action")
    # Every acp_umift variant acts with the 21-D ACP action, a DP trained on the 10-D position action too.
    acts_with = ACP_ACTION_DIM if policy_config.type == "acp_umift" else action.shape[-1] if action is not None else None
    robot_action_dim = ACP_ACTION_DIM if robot_config.action_mode == "acp" else POSITION_ACTION_DIM
    if acts_with is not None and acts_with != robot_action_dim:
        mode = "acp" if acts_with == ACP_ACTION_DIM else "position"
        raise PolicyRobotMismatch(
            f"the policy acts with a {acts_with}-D action and --robot.action_mode={robot_config.action_mode} takes "
            f"{robot_action_dim}: pass --robot.action_mode={mode} (every acp_umift variant, DP included, acts with the "
            f"21-D ACP action; a DP's virtual target is its reference)"
        )
    trained_fps = getattr(policy_config, "dataset_fps", None)
    if trained_fps is not None and float(robot_config.fps) != trained_fps:
        raise PolicyRobotMismatch(
            f"the policy was trained on {trained_fps:g} fps frames (its horizon and executed steps are those frames) "
            f"and --robot.fps={robot_config.fps} would play each chunk {robot_config.fps / trained_fps:g} times as fast: "
            f"pass --robot.fps={trained_fps:g}"
        )
    rgb = policy_config.input_features.get(RGB_KEY)
    if rgb is not None and tuple(rgb.shape[1:]) != (robot_config.image_height, robot_config.image_width):
        height, width = rgb.shape[1:]
        raise PolicyRobotMismatch(
            f"the policy was trained on {height}x{width} images and --robot.image_height/width give "
            f"{robot_config.image_height}x{robot_config.image_width}: pass --robot.image_height={height} "
            f"--robot.image_width={width}"
        )


def run_policy(robot, policy, preprocessor, postprocessor, duration_s: float, task: str = "") -> DeployReport:
    """The deployment loop: observe -> policy inputs -> select_action -> send_action, at the robot's fps."""
    import torch

    from lerobot_umift.control.safety import SafetyThresholdExceeded
    from lerobot_umift.deploy.observation import policy_inputs

    fps = robot.config.fps
    depth_unit = getattr(policy.config, "depth_unit", "mm")
    steps = int(round(duration_s * fps))
    stopped_by = ""
    started = time.monotonic()
    policy.reset()
    from lerobot_umift.features import STATE_NAMES

    names = list(robot.action_features)
    done = 0
    try:
        for done in range(1, steps + 1):
            tick_start = time.monotonic()
            observation = robot.get_observation()
            state = np.array([observation[name] for name in STATE_NAMES], dtype=np.float32)
            inputs = policy_inputs(state, observation["rgb"], observation["depth"], observation["wrench_window"], depth_unit)
            batch = {key: torch.from_numpy(value).unsqueeze(0) for key, value in inputs.items()}
            batch["task"] = [task]
            with torch.inference_mode():
                action = postprocessor(policy.select_action(preprocessor(batch)))
            action = action.squeeze(0).cpu().numpy()
            if action.shape != (len(names),):
                raise PolicyRobotMismatch(
                    f"the policy gave a {action.shape[-1]}-D action and the robot takes {len(names)} ({names[0]} ...): "
                    f"check --robot.action_mode"
                )
            robot.send_action(dict(zip(names, action.tolist())))
            if robot.config.control_mode == "thread":
                time.sleep(max(0.0, 1.0 / fps - (time.monotonic() - tick_start)))
    except SafetyThresholdExceeded as error:
        stopped_by = str(error)
        logger.error("deployment stopped: %s", error)
    arm = robot.arm
    return DeployReport(
        steps=done,
        policy_seconds=done / fps,
        wall_seconds=time.monotonic() - started,
        rejected_actions=arm.rejected_actions if arm else 0,
        clipped_targets=arm.clipped_targets if arm else 0,
        stopped_by=stopped_by,
        timing=arm.timing() if arm else {},
    )


def main(argv: list[str] | None = None) -> int:
    """Parse LeRobot-style flags and deploy."""
    import sys

    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from lerobot.robots.utils import make_robot_from_config
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]

    @parser.wrap()
    def _deploy(cfg: DeployConfig) -> int:
        try:
            check_policy_fits_robot(cfg.policy, cfg.robot)
        except PolicyRobotMismatch as error:
            print(f"umift deploy: {error}", file=sys.stderr)
            return 2
        policy = get_policy_class(cfg.policy.type).from_pretrained(cfg.policy.pretrained_path, config=cfg.policy)
        policy.to(cfg.device)
        policy.eval()
        preprocessor, postprocessor = make_pre_post_processors(
            cfg.policy, pretrained_path=cfg.policy.pretrained_path, preprocessor_overrides={"device_processor": {"device": cfg.device}}
        )
        robot = make_robot_from_config(cfg.robot)
        robot.connect()
        try:
            report = run_policy(robot, policy, preprocessor, postprocessor, cfg.duration, cfg.task)
        except KeyboardInterrupt:
            logger.warning("interrupted: holding the arm")
            raise
        finally:
            robot.disconnect()
        print(
            f"deployed {report.steps} steps ({report.policy_seconds:.1f} s policy time, {report.wall_seconds:.1f} s wall); "
            f"refused actions {report.rejected_actions}, clipped targets {report.clipped_targets}; "
            f"control rate {report.timing.get('control_rate_hz', float('nan')):.1f} Hz"
            + (f"; STOPPED: {report.stopped_by}" if report.stopped_by else "")
        )
        return 2 if report.stopped_by else 0

    return int(_deploy() or 0)


def register(subparsers) -> None:
    """Add ``umift deploy``; its flags are LeRobot's (draccus) and pass through untouched."""
    import argparse

    parser = subparsers.add_parser(
        "deploy",
        help="run a trained policy on the umi_ft robot (sim or real)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        add_help=False,
    )
    parser.add_argument("-h", "--help", action="help", help="show this help and exit")
    parser.set_defaults(func=lambda args: main(args.flags), passthrough=True, flags=[])
