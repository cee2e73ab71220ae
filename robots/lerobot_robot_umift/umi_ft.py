"""LeRobot adapter of the deployed UMI-FT arm (``--robot.type=umi_ft``).

Observation features: ``rgb`` (H, W, 3), ``depth`` (H, W, 1) float32 metres, the 22 named state
floats of ``lerobot_umift.features.STATE_NAMES`` and the joint angles ``joint_<i>.pos``. The
observation dict also carries ``wrench_window`` (32, 12), the policy's force input, which is not
a dataset feature (LeRobot records only floats and images); ``umift deploy`` passes it on.
Action features: the 21 ``ACP_ACTION_NAMES`` (``action_mode=acp``) or the 10
``POSITION_ACTION_NAMES``. ``send_action`` hands the action to the 500 Hz compliance loop.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError

from lerobot_umift.deploy.arm import CompliantArm, CompliantArmConfig, WorkspaceBox
from lerobot_umift.features import ACP_ACTION_NAMES, POSITION_ACTION_NAMES, STATE_NAMES
from lerobot_umift.hardware.shutdown import run_every_step

from .config_umi_ft import UmiFtConfig

logger = logging.getLogger(__name__)

JOINT_NAMES = tuple(f"joint_{i}.pos" for i in range(6))


class SimWristCamera:
    """The simulated iPhone: the env's wrist camera, depth converted to metres."""

    renders_backend_state = True
    """It renders the physics the control loop steps: read under the loop's tick lock."""

    def __init__(self, env) -> None:
        self.env = env

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """(rgb uint8, depth metres) of the current sim state."""
        observation = self.env._observation()
        return observation["pixels"]["rgb"], observation["depth"][..., 0] / 1000.0


class UmiFt(Robot):
    """UR5e + WSG50 + UMI-FT fingers under adaptive compliance control."""

    config_class = UmiFtConfig
    name = "umi_ft"

    def __init__(self, config: UmiFtConfig) -> None:
        super().__init__(config)
        self.config = config
        self.cameras: dict = {}
        self.arm: CompliantArm | None = None
        self.env = None
        self._phone = None
        self._action_names = ACP_ACTION_NAMES if config.action_mode == "acp" else POSITION_ACTION_NAMES

    @property
    def observation_features(self) -> dict:
        """Images, state floats, joints."""
        height, width = self.config.image_height, self.config.image_width
        features: dict = {"rgb": (height, width, 3), "depth": (height, width, 1)}
        features.update(dict.fromkeys(STATE_NAMES, float))
        features.update(dict.fromkeys(JOINT_NAMES, float))
        return features

    @property
    def action_features(self) -> dict:
        """The 21-D ACP or 10-D position action, by name."""
        return dict.fromkeys(self._action_names, float)

    @property
    def is_connected(self) -> bool:
        """Whether the arm's loop runs."""
        return self.arm is not None and self.arm.connected

    def _arm_config(self) -> CompliantArmConfig:
        workspace = WorkspaceBox(tuple(self.config.workspace_min_m), tuple(self.config.workspace_max_m))
        return CompliantArmConfig(action_mode=self.config.action_mode, fps=float(self.config.fps), workspace=workspace)

    def _safety(self, loop_config):
        safety = loop_config.safety
        if self.config.grasp_axis_limit_n > 0:
            safety = dataclasses.replace(safety, grasp_axis_limit_n=self.config.grasp_axis_limit_n)
        if self.config.other_force_limit_n > 0:
            safety = dataclasses.replace(safety, other_force_limit_n=self.config.other_force_limit_n)
        return dataclasses.replace(loop_config, safety=safety)

    def _ur5e_config(self):
        from lerobot_umift.hardware.ur5e import UR5eConfig

        tcp_offset = tuple(self.config.tcp_offset) if self.config.tcp_offset else None
        return UR5eConfig(
            host=self.config.ur_host,
            tcp_offset=tcp_offset,
            workspace_min_m=tuple(self.config.workspace_min_m),
            workspace_max_m=tuple(self.config.workspace_max_m),
        )

    def real_backend_config(self):
        """The real backend's parts: the UR5e, the WSG50 and its force limit (``UmiFtConfig`` has already
        refused a force limit above the grasp-axis safety limit that :meth:`real_loop_config` applies)."""
        from lerobot_umift.hardware import RealBackendConfig
        from lerobot_umift.hardware.wsg50_client import WSG50Config

        return RealBackendConfig(
            arm=self._ur5e_config(),
            gripper=WSG50Config(host=self.config.wsg_host, port=self.config.wsg_port),
            gripper_force_limit_n=self.config.gripper_force_limit_n,
        )

    def phone_camera(self):
        """The wrist camera of ``backend=real`` (not yet listening): the phone receiver at the configured
        address, clock offset and stale limit."""
        from lerobot_umift.deploy.phone_camera import PhoneWristCamera
        from lerobot_umift.sensors.iphone import PhoneReceiverConfig

        receiver_config = PhoneReceiverConfig(
            host=self.config.phone_host,
            port=self.config.phone_port,
            token=self.config.phone_token or None,
            phone_clock_offset_s=self.config.phone_clock_offset_s,
        )
        return PhoneWristCamera(
            receiver_config, self.config.image_height, self.config.image_width, stale_after_s=self.config.phone_stale_after_s
        )

    def real_loop_config(self):
        """The compliance loop's config on the real arm: SPEC 4 defaults, the fingers' sensor offset, the
        force limits, and the admittance's speed limits no faster than the arm's step limits."""
        from lerobot_umift.control.admittance import AdmittanceConfig
        from lerobot_umift.control.fingers import FingerGeometry
        from lerobot_umift.control.loop import ComplianceLoopConfig
        from lerobot_umift.hardware.ur5e import admittance_within_arm_limits

        left, right = FingerGeometry.umift_mounts(self.config.pad_to_sensor_m)
        admittance = admittance_within_arm_limits(AdmittanceConfig(), self._ur5e_config())
        return self._safety(ComplianceLoopConfig(admittance=admittance, geometry=FingerGeometry(left=left, right=right)))

    def _connect_sim(self) -> None:
        from lerobot_umift.sim.env import UmiftEnv

        self.env = UmiftEnv(
            task=self.config.task,
            scenario=self.config.scenario,
            action_mode=self.config.action_mode,
            fps=self.config.fps,
            observation_height=self.config.image_height,
            observation_width=self.config.image_width,
        )
        self.env.reset(seed=self.config.seed)
        self.arm = CompliantArm(
            self.env.backend,
            SimWristCamera(self.env),
            self._safety(self.env.loop_config),
            self._arm_config(),
            runner_mode=self.config.control_mode,
            pace_wall_clock=self.config.control_mode == "thread",
        )
        self.arm.connect(start_backend=False)

    def _connect_real(self) -> None:
        from lerobot_umift.hardware import RealUmiFtBackend
        from lerobot_umift.hardware.coinft_source import CoinFTWrenchSource
        from lerobot_umift.sensors.coinft import CoinFTReader, CoinFTReaderConfig

        if not self.config.coinft_port:
            raise ValueError("umi_ft backend=real needs --robot.coinft_port=<CoinFT serial port, e.g. /dev/ttyACM0>")
        if not (self.config.left_calibration and self.config.right_calibration):
            raise ValueError("umi_ft backend=real needs --robot.left_calibration and --robot.right_calibration (CoinFT calibration files)")
        backend_config = self.real_backend_config()
        reader = CoinFTReader(
            CoinFTReaderConfig(
                port=self.config.coinft_port, left_calibration=self.config.left_calibration, right_calibration=self.config.right_calibration
            )
        )
        backend = RealUmiFtBackend(backend_config, CoinFTWrenchSource(reader))
        camera = self.phone_camera()
        camera.start()
        self._phone = camera
        try:
            self.arm = CompliantArm(backend, camera, self.real_loop_config(), self._arm_config(), runner_mode="thread")
            self.arm.connect()
        except BaseException:
            camera.stop()
            self._phone = None
            self.arm = None
            raise

    def connect(self, calibrate: bool = True) -> None:
        """Build the backend, start the 500 Hz loop at the current pose; refused while connected."""
        if self.is_connected:
            raise DeviceAlreadyConnectedError(
                "umi_ft is already connected (its 500 Hz loop is running): disconnect() it before connecting again"
            )
        if self.config.backend == "sim":
            self._connect_sim()
        else:
            self._connect_real()

    @property
    def is_calibrated(self) -> bool:
        """Calibration lives in files (CoinFT) and the UR controller."""
        return True

    def calibrate(self) -> None:
        """Nothing to do here."""

    def configure(self) -> None:
        """Nothing to do here."""

    def get_observation(self) -> dict:
        """The latest synchronised readings (and the force window for the policy)."""
        if self.arm is None:
            raise RuntimeError("umi_ft: get_observation() before connect()")
        observed = self.arm.observe()
        observation: dict = {"rgb": observed["rgb"], "depth": observed["depth_m"][..., None].astype(np.float32)}
        observation.update(zip(STATE_NAMES, observed["state"].tolist()))
        observation.update(zip(JOINT_NAMES, observed["joints"].tolist()))
        observation["wrench_window"] = observed["wrench_window"]
        return observation

    def send_action(self, action: dict) -> dict:
        """Hand the action to the compliance loop; returns what is executed."""
        if self.arm is None:
            raise RuntimeError("umi_ft: send_action() before connect()")
        missing = [name for name in self._action_names if name not in action]
        if missing:
            raise ValueError(f"umi_ft action is missing {missing[:3]}{'...' if len(missing) > 3 else ''}: expected {self.config.action_mode} action names")
        executed = self.arm.act(np.array([float(action[name]) for name in self._action_names]))
        return dict(zip(self._action_names, executed.tolist()))

    def disconnect(self) -> None:
        """Hold the arm, stop the loop, close the sim or the phone receiver, each whatever the others raise."""
        arm, env, phone = self.arm, self.env, self._phone
        self.arm = self.env = self._phone = None
        run_every_step(
            (
                ("umi_ft arm disconnect", lambda: arm is not None and arm.disconnect()),
                ("umi_ft sim close", lambda: env is not None and env.close()),
                ("umi_ft phone receiver stop", lambda: phone is not None and phone.stop()),
            )
        )

