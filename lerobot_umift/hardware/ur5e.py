"""The UR5e arm through ``ur_rtde`` (imported lazily): servoL at 500 Hz, TCP at the fingertip centre, a safe box.

The vendor SDK is the hardware boundary: :class:`UR5eArm` takes factories that build the two
``ur_rtde`` interfaces, so tests substitute a fake SDK and check exactly what would be sent.
API used (ur_rtde ``rtde_control.RTDEControlInterface`` / ``rtde_receive.RTDEReceiveInterface``):
``RTDEControlInterface(hostname, frequency)``, ``setTcp(pose)``, ``servoL(pose, speed,
acceleration, time, lookahead_time, gain)`` (speed and acceleration unused by servoL; lookahead
0.03..0.2 s, gain 100..2000), ``servoStop(a)``, ``initPeriod()``, ``waitPeriod(t)``, ``stopScript()``,
``disconnect()``; ``RTDEReceiveInterface(hostname, frequency)``, ``getActualTCPPose()``,
``getActualQ()``. Poses are ``[x, y, z, rx, ry, rz]`` in the base frame, axis-angle rotation.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from lerobot_umift.control.admittance import AdmittanceConfig
from lerobot_umift.geometry import exp_so3, log_so3
from lerobot_umift.hardware.errors import UR5eError
from lerobot_umift.hardware.ur_pose import transform_from_ur_pose, ur_pose_from_transform

logger = logging.getLogger(__name__)

SdkFactory = Callable[[str, float], Any]


@dataclass(frozen=True)
class UR5eConfig:
    """Connection, servo parameters and safety limits of the arm.

    Args:
        host: the robot's IP address (required; the controller must be in remote-control mode).
        frequency_hz: RTDE and control rate (SPEC 4: 500 Hz, the e-Series maximum).
        servo_lookahead_s, servo_gain: servoL smoothing and tracking gain (SPEC 4: 0.1 s, 600).
        servo_speed, servo_acceleration: passed to servoL, which ignores them (ur_rtde docs).
        tcp_offset: flange-to-TCP pose ``[x, y, z, rx, ry, rz]`` (m, rad) set with ``setTcp``: the
            fingertip centre of the UMI-FT fingers on the WSG50 (measure it on your mount; ``None``
            refuses to connect rather than servo the wrong point). Its rotation must give the TCP
            frame of :mod:`lerobot_umift.control.fingers`: ``z`` along the approach (out of the
            gripper), ``y`` along the finger-closing axis pointing to the finger carrying the
            *left* CoinFT (the one read with the left calibration), ``x = y cross z``. The finger
            wrenches are fused in that frame and turned to the base frame with the measured TCP
            rotation, so a wrong rotation (jaws along flange ``x`` with a zero rotation, or the
            left/right sensors swapped) admits every contact 90 or 180 degrees off; nothing checks it.
        workspace_min_m, workspace_max_m: safe box for the TCP position in the base frame; targets
            outside are clipped with a warning. Defaults: the UR5e's 0.85 m reach, nothing below
            its mounting plane; narrow it to the task.
        max_tcp_speed_m_s, max_tcp_angular_speed_rad_s: per-command step limits relative to the
            previous target (public diffusion-policy UR controller defaults: 0.25 m/s, 0.16 rad/s).
        stop_deceleration_m_s2: tool deceleration for ``servoStop`` on hold (ur_rtde default 10).
    """

    host: str = ""
    frequency_hz: float = 500.0
    servo_lookahead_s: float = 0.1
    servo_gain: float = 600.0
    servo_speed: float = 0.5
    servo_acceleration: float = 0.5
    tcp_offset: tuple[float, float, float, float, float, float] | None = None
    workspace_min_m: tuple[float, float, float] = (-0.85, -0.85, 0.0)
    workspace_max_m: tuple[float, float, float] = (0.85, 0.85, 0.85)
    max_tcp_speed_m_s: float = 0.25
    max_tcp_angular_speed_rad_s: float = 0.16
    stop_deceleration_m_s2: float = 10.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.frequency_hz) or not 0 < self.frequency_hz <= 500.0:
            raise ValueError(f"UR5eConfig.frequency_hz must be in (0, 500] (the e-Series RTDE maximum), got {self.frequency_hz}")
        if not 0.03 <= self.servo_lookahead_s <= 0.2:
            raise ValueError(f"UR5eConfig.servo_lookahead_s must be in [0.03, 0.2] s (ur_rtde servoL range), got {self.servo_lookahead_s}")
        if not 100 <= self.servo_gain <= 2000:
            raise ValueError(f"UR5eConfig.servo_gain must be in [100, 2000] (ur_rtde servoL range), got {self.servo_gain}")
        for name in ("max_tcp_speed_m_s", "max_tcp_angular_speed_rad_s", "stop_deceleration_m_s2", "servo_speed", "servo_acceleration"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"UR5eConfig.{name} must be a positive finite number, got {value}")
        if self.tcp_offset is not None:
            offset = np.asarray(self.tcp_offset, dtype=float)
            if offset.shape != (6,) or not np.all(np.isfinite(offset)):
                raise ValueError(f"UR5eConfig.tcp_offset must be 6 finite numbers [x, y, z, rx, ry, rz], got {self.tcp_offset}")
        low, high = np.asarray(self.workspace_min_m, dtype=float), np.asarray(self.workspace_max_m, dtype=float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(np.isfinite(low)) or not np.all(np.isfinite(high)):
            raise ValueError("UR5eConfig.workspace_min_m and workspace_max_m must be 3 finite numbers each")
        if not np.all(low < high):
            raise ValueError(f"UR5eConfig.workspace_min_m {self.workspace_min_m} must be below workspace_max_m {self.workspace_max_m} on every axis")

    @property
    def period_s(self) -> float:
        """One control period (0.002 s at 500 Hz): the servoL ``time`` argument."""
        return 1.0 / self.frequency_hz


def _default_control_factory(host: str, frequency_hz: float) -> Any:
    try:
        import rtde_control
    except ImportError as error:
        raise UR5eError("ur_rtde is not installed: pip install 'lerobot_umift[ur]' (PyPI package ur-rtde)") from error
    return rtde_control.RTDEControlInterface(host, frequency_hz)


def _default_receive_factory(host: str, frequency_hz: float) -> Any:
    try:
        import rtde_receive
    except ImportError as error:
        raise UR5eError("ur_rtde is not installed: pip install 'lerobot_umift[ur]' (PyPI package ur-rtde)") from error
    return rtde_receive.RTDEReceiveInterface(host, frequency_hz)


def admittance_within_arm_limits(admittance: AdmittanceConfig, arm: UR5eConfig) -> AdmittanceConfig:
    """``admittance`` with its speed limits lowered to the arm's step limits (never raised).

    :meth:`UR5eArm.servo` moves at most ``max_tcp_speed_m_s * period`` a command from the last
    target, while the admittance integrates its own virtual body. Were the virtual body allowed to
    go faster, it would run ahead of the arm: the pose the loop believes it commands would not be
    the one sent, and the spring, the damping and the safety stop would act on the wrong state.
    Limited here, every admittance step is one the arm takes as it is.
    """
    return replace(
        admittance,
        max_linear_speed_m_s=min(admittance.max_linear_speed_m_s, arm.max_tcp_speed_m_s),
        max_angular_speed_rad_s=min(admittance.max_angular_speed_rad_s, arm.max_tcp_angular_speed_rad_s),
    )


def clip_to_box(position: np.ndarray, low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, bool]:
    """``position`` clipped into the box, and whether it had to be."""
    clipped = np.clip(position, low, high)
    return clipped, bool(np.any(clipped != position))


def limit_step(base_T_previous: np.ndarray, base_T_target: np.ndarray, max_step_m: float, max_step_rad: float) -> tuple[np.ndarray, bool]:
    """Move from ``previous`` towards ``target`` by at most ``max_step_m`` and ``max_step_rad``; and whether it was limited."""
    out = np.array(base_T_target, dtype=float)
    limited = False
    step = out[:3, 3] - base_T_previous[:3, 3]
    distance = float(np.linalg.norm(step))
    if distance > max_step_m:
        out[:3, 3] = base_T_previous[:3, 3] + step * (max_step_m / distance)
        limited = True
    previous_R_target = base_T_previous[:3, :3].T @ out[:3, :3]
    rotvec = log_so3(previous_R_target)
    angle = float(np.linalg.norm(rotvec))
    if angle > max_step_rad:
        out[:3, :3] = base_T_previous[:3, :3] @ exp_so3(rotvec * (max_step_rad / angle))
        limited = True
    return out, limited


class UR5eArm:
    """Thin edge over the two ur_rtde interfaces; not thread-safe (one control thread owns it)."""

    def __init__(self, config: UR5eConfig, control_factory: SdkFactory | None = None, receive_factory: SdkFactory | None = None) -> None:
        self.config = config
        self._control_factory = control_factory or _default_control_factory
        self._receive_factory = receive_factory or _default_receive_factory
        self.control: Any = None
        self.receive: Any = None
        self._base_T_command: np.ndarray | None = None
        self._last_rotvec: np.ndarray | None = None
        self.clipped_to_workspace = 0
        self.speed_limited = 0
        self.commands_sent = 0

    @property
    def connected(self) -> bool:
        """Whether both interfaces are up."""
        return self.control is not None and self.receive is not None

    def connect(self) -> None:
        """Open RTDE receive + control and set the TCP offset; idempotent."""
        if self.connected:
            return
        c = self.config
        if not c.host:
            raise UR5eError("UR5eConfig.host is empty: set the robot's IP address (teach pendant: Settings > Network)")
        if c.tcp_offset is None:
            raise UR5eError(
                "UR5eConfig.tcp_offset is not set: give the flange-to-fingertip-centre pose [x, y, z, rx, ry, rz] (m, rad) "
                "of your WSG50 + UMI-FT fingers, so that servoL drives the point the controllers assume"
            )
        try:
            self.receive = self._receive_factory(c.host, c.frequency_hz)
            self.control = self._control_factory(c.host, c.frequency_hz)
        except UR5eError:
            self.receive = self.control = None
            raise
        except Exception as error:  # ur_rtde raises RuntimeError subclasses from C++
            self.receive = self.control = None
            raise UR5eError(
                f"cannot connect to the UR5e at {c.host} through RTDE ({error}): is the robot powered, in remote-control "
                "mode, reachable (ping it), and not already driven by another RTDE client?"
            ) from error
        if self.control.setTcp(list(map(float, c.tcp_offset))) is False:
            raise UR5eError(f"UR5e at {c.host} refused setTcp({list(c.tcp_offset)}): is the control script running (robot not in protective stop)?")
        self._base_T_command = self.read_tcp_pose()
        self._last_rotvec = ur_pose_from_transform(self._base_T_command)[3:]

    def _require(self) -> None:
        if not self.connected:
            raise UR5eError("UR5e is not connected: call connect() first")

    def read_tcp_pose(self) -> np.ndarray:
        """``base_T_tcp`` as measured (getActualTCPPose, with the TCP offset applied by the controller)."""
        self._require()
        return transform_from_ur_pose(np.asarray(self.receive.getActualTCPPose(), dtype=float))

    def read_joint_positions(self) -> np.ndarray:
        """The six joint angles in rad (getActualQ)."""
        self._require()
        q = np.asarray(self.receive.getActualQ(), dtype=float)
        if q.shape != (6,):
            raise UR5eError(f"getActualQ returned {q.shape} values, expected 6: is the RTDE receive interface connected?")
        return q

    def servo(self, base_T_target: np.ndarray) -> np.ndarray:
        """Send one servoL target (clipped to the box and the step limits); returns what was sent."""
        self._require()
        c = self.config
        target = np.array(base_T_target, dtype=float)
        if target.shape != (4, 4) or not np.all(np.isfinite(target)):
            raise ValueError(f"servo target must be a finite 4x4 transform, got shape {target.shape}")
        position, clipped = clip_to_box(target[:3, 3], np.asarray(c.workspace_min_m), np.asarray(c.workspace_max_m))
        if clipped:
            self.clipped_to_workspace += 1
            if self.clipped_to_workspace == 1 or self.clipped_to_workspace % 500 == 0:
                logger.warning(
                    "UR5e target %s outside the safe workspace %s..%s: clipped to %s (%d times so far)",
                    np.round(target[:3, 3], 4).tolist(), c.workspace_min_m, c.workspace_max_m, np.round(position, 4).tolist(), self.clipped_to_workspace,
                )
            target[:3, 3] = position
        assert self._base_T_command is not None
        target, limited = limit_step(self._base_T_command, target, c.max_tcp_speed_m_s * c.period_s, c.max_tcp_angular_speed_rad_s * c.period_s)
        self.speed_limited += int(limited)
        pose = ur_pose_from_transform(target, self._last_rotvec)
        ok = self.control.servoL(pose.tolist(), c.servo_speed, c.servo_acceleration, c.period_s, c.servo_lookahead_s, c.servo_gain)
        if ok is False:
            raise UR5eError(f"UR5e at {c.host} refused servoL: protective stop, or the RTDE control script stopped? (check the pendant)")
        self._base_T_command, self._last_rotvec = target, pose[3:]
        self.commands_sent += 1
        return target

    def hold(self) -> None:
        """Stop servoing where the arm is (servoStop); the next servo() starts from the measured pose."""
        self._require()
        self.control.servoStop(self.config.stop_deceleration_m_s2)
        self._base_T_command = self.read_tcp_pose()
        self._last_rotvec = ur_pose_from_transform(self._base_T_command, self._last_rotvec)[3:]

    def init_period(self) -> Any:
        """Start of a control period on the SDK's clock (ur_rtde initPeriod)."""
        self._require()
        return self.control.initPeriod()

    def wait_period(self, period_start: Any) -> None:
        """Sleep/spin to the end of the period begun at ``period_start`` (ur_rtde waitPeriod)."""
        self._require()
        self.control.waitPeriod(period_start)

    def disconnect(self) -> None:
        """Stop servoing, stop the control script and close both interfaces; idempotent, never raises the SDK's errors."""
        control, receive = self.control, self.receive
        self.control = self.receive = None
        for action in (
            lambda: control and control.servoStop(self.config.stop_deceleration_m_s2),
            lambda: control and control.stopScript(),
            lambda: control and control.disconnect(),
            lambda: receive and receive.disconnect(),
        ):
            try:
                action()
            except Exception as error:  # closing must go on through every step
                logger.warning("UR5e disconnect step failed: %s", error)
