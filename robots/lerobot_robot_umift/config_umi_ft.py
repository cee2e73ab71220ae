"""Config of the deployed UMI-FT robot ``umi_ft``: UR5e + WSG50 + UMI-FT fingers, simulated or real."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

from lerobot_umift.config_refusals import logs_refusals
from lerobot_umift.control.safety import SafetyConfig
from lerobot_umift.hardware.wsg50_client import WSG50Config
from lerobot_umift.recording.assembler import DEFAULT_PHONE_STALE_AFTER_S

BACKENDS = ("sim", "real")
CONTROL_MODES = ("lockstep", "thread")


@RobotConfig.register_subclass("umi_ft")
@logs_refusals
@dataclass(kw_only=True)
class UmiFtConfig(RobotConfig):
    """The compliance-controlled arm a trained policy runs on.

    Args:
        backend: ``sim`` (MuJoCo, the tasks of ``gym_umift``) or ``real`` (ur_rtde + WSG50 + CoinFT).
        action_mode: ``acp`` (21-D: reference, virtual target, stiffness, width, grasp force) or
            ``position`` (10-D pose9 + width, stiff: for a policy that acts with a position action; every
            acp_umift variant, its DP baseline included, acts with the 21-D ACP action).
        fps: policy rate; each action is ramped in over one period by the 500 Hz loop.
        image_height, image_width: wrist camera frame size (match the training dataset).
        control_mode: ``lockstep`` (sim only: each action runs exactly 1/fps of sim time) or
            ``thread`` (the 500 Hz loop runs in the background, paced in wall-clock time).
        task, scenario, seed: the simulated task (``backend=sim``).
        ur_host, wsg_host, wsg_port, coinft_port, left_calibration, right_calibration,
        tcp_offset, phone_host, phone_port, phone_token: the real hardware (``backend=real``);
            ``tcp_offset`` is the fingertip-centre TCP in the UR flange frame, [x, y, z, rx, ry, rz],
            and has no safe default. Its rotation must make the TCP frame the one the finger
            wrenches are fused in (``lerobot_umift.control.fingers``): ``z`` along the approach
            (out of the gripper), ``y`` along the finger-closing axis pointing to the finger that
            carries the left CoinFT (``left_calibration``), ``x = y cross z``; with a zero rotation
            that means the WSG jaws close along the flange ``y`` axis. A wrong rotation, or swapped
            left/right sensors, turns every contact 90 or 180 degrees and nothing checks it.
            The phone streams to the receiver at phone_host:phone_port.
        phone_clock_offset_s: ``backend=real``: laptop time minus phone time (0 when the phone is
            NTP-synchronised); a phone more than 0.5 s off is refused at connect, naming the value that fits.
        phone_stale_after_s: ``backend=real``: an observation whose newest phone RGB or depth frame is
            older than this stops the run (0.5 s; raising it lets the policy act on older images).
        grasp_axis_limit_n, other_force_limit_n: CoinFT safety thresholds (SPEC 4; the sim task's
            own limits apply when left at 0, and SPEC 4's 25 N / 20 N on the real arm).
        gripper_force_limit_n: ``backend=real``: the WSG50's force limit (N), set at connect. Closing
            commands are moves past the object, so the first contact squeezes at this force
            whatever the grasp-force loop asks: it must not exceed the grasp-axis safety limit, or
            every grasp would trip the safety stop (and the hold keeps the squeeze). Default 20 N,
            below SPEC 4's 25 N limit with margin for overshoot and sensor noise; refused above the
            grasp-axis limit in force.
        workspace_min_m, workspace_max_m: the box (robot base frame, metres, [x, y, z]) every TCP
            target is clipped to, by the compliance arm and (``backend=real``) again by the UR5e
            before each servoL. Default: the UR5e's 0.85 m reach, nothing below its mounting plane;
            narrow it to the task.
        pad_to_sensor_m: ``backend=real``: how far each CoinFT's origin sits behind its finger pad,
            along the grasp axis (measure it on the finger CAD; the simulator's fingers have 0).
    """

    backend: str = "sim"
    action_mode: str = "acp"
    fps: int = 10
    image_height: int = 224
    image_width: int = 224
    control_mode: str = "lockstep"
    task: str = "WhiteboardWipe-v0"
    scenario: str = "normal"
    seed: int = 0
    ur_host: str = ""
    wsg_host: str = "192.168.1.20"
    wsg_port: int = 1000
    coinft_port: str = ""
    left_calibration: str = ""
    right_calibration: str = ""
    tcp_offset: list[float] | None = None
    phone_host: str = "127.0.0.1"
    phone_port: int = 5555
    phone_token: str = ""
    phone_clock_offset_s: float = 0.0
    phone_stale_after_s: float = DEFAULT_PHONE_STALE_AFTER_S
    grasp_axis_limit_n: float = 0.0
    other_force_limit_n: float = 0.0
    pad_to_sensor_m: float = 0.0
    gripper_force_limit_n: float = 20.0
    workspace_min_m: list[float] = field(default_factory=lambda: [-0.85, -0.85, 0.0])
    workspace_max_m: list[float] = field(default_factory=lambda: [0.85, 0.85, 0.85])

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.backend not in BACKENDS:
            raise ValueError(f"umi_ft backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.action_mode not in ("acp", "position"):
            raise ValueError(f"umi_ft action_mode must be 'acp' or 'position', got {self.action_mode!r}")
        if self.control_mode not in CONTROL_MODES:
            raise ValueError(f"umi_ft control_mode must be one of {CONTROL_MODES}, got {self.control_mode!r}")
        if self.backend == "real" and self.control_mode != "thread":
            self.control_mode = "thread"  # a real arm cannot wait for the policy: the loop always runs
        if self.backend == "real" and not self.ur_host:
            raise ValueError("umi_ft backend=real needs --robot.ur_host=<UR5e IP address>")
        for name in ("grasp_axis_limit_n", "other_force_limit_n"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"umi_ft {name} must be 0 (the default limit) or a positive number of newtons, got {value}")
        if not math.isfinite(self.phone_clock_offset_s):
            raise ValueError(f"umi_ft --robot.phone_clock_offset_s must be finite seconds, got {self.phone_clock_offset_s}")
        if not (math.isfinite(self.phone_stale_after_s) and self.phone_stale_after_s > 0):
            raise ValueError(
                f"umi_ft --robot.phone_stale_after_s must be positive seconds (how old a phone frame may be), "
                f"got {self.phone_stale_after_s}"
            )
        if not math.isfinite(self.pad_to_sensor_m) or not 0.0 <= self.pad_to_sensor_m < 0.05:
            raise ValueError(f"umi_ft pad_to_sensor_m must be in [0, 0.05) m (sensor behind its pad), got {self.pad_to_sensor_m}")
        if self.pad_to_sensor_m and self.backend != "real":
            raise ValueError("umi_ft pad_to_sensor_m is for backend=real; the simulated fingers have their sensors at the pads")
        grasp_limit_n = self.grasp_axis_limit_n or SafetyConfig().grasp_axis_limit_n
        force_ceiling_n = min(grasp_limit_n, WSG50Config.force_limit_n)
        if not math.isfinite(self.gripper_force_limit_n) or not 0 < self.gripper_force_limit_n <= force_ceiling_n:
            raise ValueError(
                f"umi_ft --robot.gripper_force_limit_n must be in (0, {force_ceiling_n:g}] N: the fingers squeeze "
                f"at this force on contact, and above the grasp-axis safety limit ({grasp_limit_n:g} N, "
                f"--robot.grasp_axis_limit_n) every grasp would trip the safety stop; got {self.gripper_force_limit_n}"
            )
        for name in ("workspace_min_m", "workspace_max_m"):
            corner = getattr(self, name)
            if len(corner) != 3 or not all(math.isfinite(v) for v in corner):
                raise ValueError(
                    f"umi_ft --robot.{name} must be 3 finite numbers [x, y, z] (base frame, m), got {corner}"
                )
        if not all(lo < hi for lo, hi in zip(self.workspace_min_m, self.workspace_max_m)):
            raise ValueError(
                f"umi_ft --robot.workspace_min_m {list(self.workspace_min_m)} must be below --robot.workspace_max_m "
                f"{list(self.workspace_max_m)} on every axis"
            )
        if self.fps <= 0 or 500 % self.fps:
            raise ValueError(f"umi_ft fps must divide the 500 Hz control rate (e.g. 5, 10, 20), got {self.fps}")
