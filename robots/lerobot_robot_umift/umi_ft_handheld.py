"""LeRobot adapters of the handheld UMI-FT: a robot whose observations are the device's frames and
a teleoperator whose actions are the device's own TCP pose and gripper width.

Observation features (known before ``connect()``): ``rgb`` (H, W, 3) uint8, ``depth`` (H, W, 1)
float32 metres (LeRobot stores it as a depth map), then named floats: the 22-D state of
``lerobot_umift.features.STATE_NAMES`` followed by the flattened lossless wrench block
(``features.flat_block_names``), which ``umift label`` turns back into 2-D features.

Record with ``--dataset.reset_time_s=0``: the handheld has nothing to reset, and LeRobot 0.6.1 saves an
episode only after its reset phase (60 s by default), while the device keeps streaming. A dropout in
that phase keeps the episode (see :meth:`UmiFtHandheld.get_observation`); Ctrl-C there loses it.
"""

from __future__ import annotations

import logging
import sys

from lerobot.robots.robot import Robot
from lerobot.teleoperators.teleoperator import Teleoperator

from lerobot_umift.features import HANDHELD_ACTION_NAMES, raw_state_names
from lerobot_umift.recording.assembler import StreamDropout, action_of, observation_of
from lerobot_umift.recording.device import HandheldDevice, HandheldSourceSettings, acquire_device, release_device

from .config_umi_ft_handheld import UmiFtHandheldConfig, UmiFtHandheldTeleopConfig

logger = logging.getLogger(__name__)


class _SharedDeviceSide:
    """The lifecycle both sides share: each joins the one :class:`HandheldDevice` of its settings.

    The robot side (observations) and the teleoperator side (actions) of ``lerobot-record`` are two
    objects over one device connection; the first to connect opens it, the last to disconnect closes it.
    The device has no motors, so there is nothing to calibrate or configure.
    """

    settings: HandheldSourceSettings
    _device: HandheldDevice | None
    _side = "device"

    @property
    def is_connected(self) -> bool:
        """Whether the shared device is connected."""
        return self._device is not None and self._device.connected

    def connect(self, calibrate: bool = True) -> None:
        """Connect (or join) the shared device."""
        self._device = acquire_device(self.settings, self._side)
        self._device.connect()

    @property
    def is_calibrated(self) -> bool:
        """The device has no motors to calibrate."""
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate here: CoinFT calibration is a file (see `umift coinft calibrate`)."""

    def configure(self) -> None:
        """Nothing to configure."""

    def disconnect(self) -> None:
        """Leave the shared device (the last user disconnects it)."""
        if self._device is not None:
            release_device(self.settings)
            self._device = None


def in_lerobot_record_reset_phase() -> bool:
    """Whether the caller is ``lerobot-record``'s reset loop: LeRobot 0.6.1's ``record_loop`` run without a dataset.

    LeRobot saves an episode only after that loop, so a dropout raised there would lose an episode that
    was recorded whole. False wherever the loop is not found (another caller, another LeRobot).
    """
    record_module = sys.modules.get("lerobot.scripts.lerobot_record")
    filename = getattr(record_module, "__file__", None)
    if filename is None:
        return False
    frame = sys._getframe(1)
    while frame is not None:
        # By name and file: the module's ``record_loop`` is a decorator's wrapper around this code.
        if frame.f_code.co_name == "record_loop" and frame.f_code.co_filename == filename:
            return frame.f_locals.get("dataset", True) is None
        frame = frame.f_back
    return False


class UmiFtHandheld(_SharedDeviceSide, Robot):
    """The recorder side of the handheld device (``--robot.type=umi_ft_handheld``)."""

    config_class = UmiFtHandheldConfig
    name = "umi_ft_handheld"
    _side = "robot"

    def __init__(self, config: UmiFtHandheldConfig) -> None:
        super().__init__(config)
        self.config = config
        self.settings = config.device_settings()
        self.cameras: dict = {}
        self._device: HandheldDevice | None = None
        self._block_rows = self.settings_block_rows()
        self._state_names = raw_state_names(self._block_rows)
        self._reset_phase_dropout = False

    def settings_block_rows(self) -> int:
        """Rows of the flattened wrench block for this fps."""
        from lerobot_umift.features import wrench_block_rows

        return wrench_block_rows(self.settings.fps)

    @property
    def observation_features(self) -> dict:
        """Images first, then the raw state floats."""
        height, width = self.settings.image_height, self.settings.image_width
        features: dict = {"rgb": (height, width, 3), "depth": (height, width, 1)}
        features.update(dict.fromkeys(self._state_names, float))
        return features

    @property
    def action_features(self) -> dict:
        """The handheld action: TCP pose9 + gripper width (the teleoperator's keys)."""
        return dict.fromkeys(HANDHELD_ACTION_NAMES, float)

    def get_observation(self) -> dict:
        """Assemble the frame at the device's current time.

        A dropout raises :class:`StreamDropout`, which ends ``lerobot-record``: the episode being recorded
        is lost, the saved ones are kept. In lerobot-record's reset phase, where the episode just recorded
        still awaits its save, a dropout instead repeats the last frame (the reset loop records nothing),
        so that episode is saved; the next episode then stops on the dropout if the device has not come back.
        """
        if self._device is None:
            raise RuntimeError("umi_ft_handheld: get_observation() before connect()")
        try:
            frame = self._device.capture()
        except StreamDropout as error:
            if self._device.last_frame is not None and in_lerobot_record_reset_phase():
                if not self._reset_phase_dropout:
                    logger.warning(
                        "UMI-FT device dropped out during lerobot-record's reset phase: the episode just recorded is "
                        "still saved; recording stops at the next episode unless the device comes back "
                        "(record with --dataset.reset_time_s=0: the handheld has nothing to reset): %s",
                        error,
                    )
                self._reset_phase_dropout = True
                return observation_of(self._device.last_frame, self.settings.fps)
            logger.warning(
                "UMI-FT device dropped out: the episode being recorded is lost (saved episodes are kept): %s", error
            )
            raise
        self._reset_phase_dropout = False
        return observation_of(frame, self.settings.fps)

    def send_action(self, action: dict) -> dict:
        """A handheld device has nothing to actuate: the action is returned as recorded."""
        return action


class UmiFtHandheldTeleop(_SharedDeviceSide, Teleoperator):
    """The action side of the handheld device (``--teleop.type=umi_ft_handheld``)."""

    config_class = UmiFtHandheldTeleopConfig
    name = "umi_ft_handheld"
    _side = "teleop"

    def __init__(self, config: UmiFtHandheldTeleopConfig) -> None:
        super().__init__(config)
        self.config = config
        self.settings = config.device_settings()
        self._device: HandheldDevice | None = None

    @property
    def action_features(self) -> dict:
        """TCP pose9 + gripper width."""
        return dict.fromkeys(HANDHELD_ACTION_NAMES, float)

    @property
    def feedback_features(self) -> dict:
        """No feedback."""
        return {}

    def get_action(self) -> dict:
        """The pose and width of the frame the robot side assembled last (or a fresh one)."""
        if self._device is None:
            raise RuntimeError("umi_ft_handheld teleop: get_action() before connect()")
        return action_of(self._device.last_frame or self._device.capture())

    def send_feedback(self, feedback: dict) -> None:
        """No feedback channel."""
