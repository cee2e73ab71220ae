"""Configs of the handheld UMI-FT recorder: robot ``umi_ft_handheld`` and teleoperator ``umi_ft_handheld``.

Both describe the same physical device and share one connection; pass the same device flags to
both (``--robot.source=replay --robot.session=DIR --teleop.source=replay --teleop.session=DIR``): the
connection refuses settings that differ. Record with ``--dataset.reset_time_s=0``: the handheld has
nothing to reset, and LeRobot 0.6.1 saves each episode only after its reset phase (60 s by default).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from lerobot.robots.config import RobotConfig
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_umift.config_refusals import logs_refusals
from lerobot_umift.recording.assembler import DEFAULT_PHONE_STALE_AFTER_S, DEFAULT_WRENCH_STALE_AFTER_S
from lerobot_umift.recording.device import HandheldSourceSettings
from lerobot_umift.sensors.coinft.reader import DEFAULT_FRAME_TIMEOUT_S


@dataclass(kw_only=True)
class HandheldDeviceFields:
    """The device-source fields shared by the robot and teleoperator configs (see HandheldSourceSettings)."""

    source: str = "replay"
    session: str | None = None
    replay_speed: float = 1.0
    fps: int = 10
    image_height: int = 240
    image_width: int = 320
    coinft_port: str | None = None
    left_calibration: str | None = None
    right_calibration: str | None = None
    phone_host: str = "127.0.0.1"
    phone_port: int = 5555
    phone_token: str | None = None
    phone_clock_offset_s: float = 0.0
    width_calibration: str | None = None
    coinft_frame_timeout_s: float = DEFAULT_FRAME_TIMEOUT_S
    wrench_stale_after_s: float = DEFAULT_WRENCH_STALE_AFTER_S
    phone_stale_after_s: float = DEFAULT_PHONE_STALE_AFTER_S

    def device_settings(self) -> HandheldSourceSettings:
        """The (validated) settings of the shared device connection."""
        names = {f.name for f in fields(HandheldSourceSettings)}
        return HandheldSourceSettings(**{name: getattr(self, name) for name in names})


@RobotConfig.register_subclass("umi_ft_handheld")
@logs_refusals
@dataclass(kw_only=True)
class UmiFtHandheldConfig(RobotConfig, HandheldDeviceFields):
    """The handheld device seen as a robot: its observations are what a dataset frame records."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.device_settings()


@TeleoperatorConfig.register_subclass("umi_ft_handheld")
@logs_refusals
@dataclass(kw_only=True)
class UmiFtHandheldTeleopConfig(TeleoperatorConfig, HandheldDeviceFields):
    """The handheld device seen as a teleoperator: its action is where the hand put the gripper."""

    def __post_init__(self) -> None:
        self.device_settings()
