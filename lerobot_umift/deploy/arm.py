"""The deployed UMI-FT arm as one object: backend + compliance runner + wrist camera + action checks.

:class:`CompliantArm` is what the LeRobot robot type ``umi_ft`` wraps, for the simulated and the
real backend alike. A policy action goes through three gates before it reaches the controllers:
shape/NaN/pose checks and the stiffness range (a bad action is refused, counted and warned about,
and the last safe targets are held), then the workspace box (positions clipped, with a warning).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from lerobot_umift.backends.interface import RobotBackend
from lerobot_umift.control.loop import ComplianceLoop, ComplianceLoopConfig
from lerobot_umift.control.runner import ControlRunner
from lerobot_umift.control.stiffness import K_MAX_N_PER_M
from lerobot_umift.control.targets import ControlTargets, InvalidActionError, action_to_targets, position_action_to_targets
from lerobot_umift.features import ACP_ACTION_DIM, POSITION_ACTION_DIM, STATE_DIM
from lerobot_umift.geometry import matrix_to_pose9
from lerobot_umift.hardware.shutdown import run_every_step
from lerobot_umift.recording.alignment import wrench_window

logger = logging.getLogger(__name__)

ACTION_MODES = ("acp", "position")


class WristCamera(Protocol):
    """The phone (or its simulated twin): one RGB-D frame at the current time.

    A camera that renders the backend's own state (the simulated phone) says so with a class attribute
    ``renders_backend_state = True``: it is then read under the control runner's tick lock, so its frame
    and the arm's state are of the same tick. The real phone is read outside it.
    """

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 metres)."""


@dataclass(frozen=True)
class WorkspaceBox:
    """Axis-aligned box (robot base frame, metres) the TCP targets must stay in."""

    min_m: tuple[float, float, float] = (-0.9, -0.9, 0.0)
    max_m: tuple[float, float, float] = (0.9, 0.9, 1.0)

    def __post_init__(self) -> None:
        if len(self.min_m) != 3 or len(self.max_m) != 3 or any(lo >= hi for lo, hi in zip(self.min_m, self.max_m)):
            raise ValueError(f"WorkspaceBox needs min_m < max_m on every axis, got {self.min_m} .. {self.max_m}")

    def clip(self, position_m: np.ndarray) -> tuple[np.ndarray, bool]:
        """The position clipped into the box and whether it had to be."""
        clipped = np.clip(position_m, self.min_m, self.max_m)
        return clipped, bool(np.any(clipped != position_m))


@dataclass(frozen=True)
class CompliantArmConfig:
    """How actions are taken and executed.

    Args:
        action_mode: ``acp`` (21-D, compliant) or ``position`` (10-D, stiff; the DP baseline).
        fps: policy rate; each action is ramped in over one period.
        workspace: the box the reference pose is clipped to (the virtual target moves with it).
        clamp_stiffness: clip out-of-range stiffness (counted) instead of refusing the action.
    """

    action_mode: str = "acp"
    fps: float = 10.0
    workspace: WorkspaceBox = field(default_factory=WorkspaceBox)
    clamp_stiffness: bool = False

    def __post_init__(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"CompliantArmConfig.fps must be positive, got {self.fps}")

    @property
    def action_dim(self) -> int:
        """21 or 10."""
        return ACP_ACTION_DIM if self.action_mode == "acp" else POSITION_ACTION_DIM


class CompliantArm:
    """Backend, compliance runner and camera behind a small observe / act API."""

    def __init__(
        self,
        backend: RobotBackend,
        camera: WristCamera | None,
        loop_config: ComplianceLoopConfig | None = None,
        config: CompliantArmConfig | None = None,
        runner_mode: str = "thread",
        pace_wall_clock: bool = False,
    ) -> None:
        self.backend = backend
        self.camera = camera
        self.config = config or CompliantArmConfig()
        self.loop = ComplianceLoop(backend, loop_config)
        self.runner = ControlRunner(self.loop, runner_mode, pace_wall_clock=pace_wall_clock)
        self.rejected_actions = 0
        self.clipped_targets = 0
        self.last_safe_action: np.ndarray | None = None
        self.connected = False

    def connect(self, start_backend: bool = True) -> None:
        """Connect the backend (unless ``start_backend`` is False) and start the 500 Hz loop at the current pose.

        Refused on a connected arm (a second loop would servo the same robot). If the loop cannot
        start, the backend this call connected is released again before the error is raised.
        """
        if self.connected:
            raise RuntimeError("CompliantArm is already connected: disconnect() it before connecting again")
        if start_backend:
            self.backend.connect()
        try:
            self.runner.start()
        except BaseException:
            if start_backend:
                try:
                    self.backend.disconnect()
                except Exception as error:  # the start failure is what the caller needs
                    logger.error("releasing the backend after a failed start failed too: %s", error)
            raise
        self.connected = True

    def disconnect(self) -> None:
        """Hold the arm, stop the loop, release the backend; the backend is released even if the hold raises."""
        if not self.connected:
            return
        self.connected = False
        run_every_step(
            (("compliance loop stop and hold", self.runner.stop), ("backend disconnect", self.backend.disconnect))
        )

    # ---- actions ----
    def _targets(self, action: np.ndarray) -> ControlTargets:
        if self.config.action_mode == "acp":
            return action_to_targets(action, clamp_stiffness=self.config.clamp_stiffness)
        return position_action_to_targets(action)

    def _clip_to_workspace(self, targets: ControlTargets) -> ControlTargets:
        """The reference clipped into the workspace box, the virtual target moved with it.

        The reference-to-virtual offset is the force the action asks for (``f / k``, SPEC 5) and the
        stiffness is built around its direction, so the pair moves as one: clipping the virtual target
        on its own would shorten the offset and turn it into the stiff axes (a press would push
        sideways). A virtual target past the box (a press into a surface at the box's edge) therefore
        stays past it; the real UR5e clips each commanded TCP pose to the box again before servoL.
        """
        reference = targets.world_T_reference.copy()
        reference[:3, 3], clipped = self.config.workspace.clip(reference[:3, 3])
        if not clipped:
            return targets
        self.clipped_targets += 1
        logger.warning("umi_ft: target outside the workspace box %s..%s, clipped", self.config.workspace.min_m, self.config.workspace.max_m)
        virtual = targets.world_T_virtual.copy()
        virtual[:3, 3] += reference[:3, 3] - targets.world_T_reference[:3, 3]
        return dataclasses.replace(targets, world_T_reference=reference, world_T_virtual=virtual)

    def act(self, action) -> np.ndarray:
        """Execute one policy action; returns what is executed (the last safe action if this one is refused).

        Safety stops and loop errors are raised here (:class:`SafetyThresholdExceeded`).
        """
        values = np.asarray(action, dtype=float).reshape(-1)
        try:
            if values.shape != (self.config.action_dim,):
                raise InvalidActionError(
                    f"{self.config.action_mode} action must have {self.config.action_dim} values, got {values.shape[0]}"
                )
            targets = self._clip_to_workspace(self._targets(values))
        except InvalidActionError as error:
            self.rejected_actions += 1
            logger.warning("umi_ft: action refused (%d so far), holding the last safe target: %s", self.rejected_actions, error)
            self.runner.raise_if_stopped()
            if self.runner.mode == "lockstep":
                self.runner.advance(1.0 / self.config.fps)
            return self.last_safe_action if self.last_safe_action is not None else self.hold_action()
        self.runner.submit(targets, ramp_s=1.0 / self.config.fps)
        self.last_safe_action = values
        if self.runner.mode == "lockstep":
            self.runner.advance(1.0 / self.config.fps)
        return values

    def hold_action(self) -> np.ndarray:
        """The action the arm executes before any safe one: hold the pose the loop started at, stiff,
        the fingers where they are, no squeeze (what act() reports when the first action is refused)."""
        targets = self.loop.targets
        if targets is None:
            raise RuntimeError("CompliantArm.hold_action() before connect()")
        pose = matrix_to_pose9(targets.world_T_reference)
        if self.config.action_mode == "position":
            return np.concatenate([pose, [targets.gripper_width_m]])
        return np.concatenate([pose, pose, [K_MAX_N_PER_M, targets.gripper_width_m, 0.0]])

    # ---- observations ----
    def wrench_window(self) -> np.ndarray:
        """The policy's force window (32, 12) from the samples the loop consumed, oldest first."""
        return self.observe_window(*self.loop.wrench_history())

    @staticmethod
    def observe_window(times: np.ndarray, history: np.ndarray) -> np.ndarray:
        """The (32, 12) window ending at the newest of these samples."""
        return wrench_window(times, history.reshape(-1, 12), times[-1] if len(times) else 0.0)

    def observe(self) -> dict[str, np.ndarray]:
        """state (22), joints (6), wrench window (32, 12), and the camera's rgb / depth (metres)."""
        self.runner.raise_if_stopped()
        renders_backend_state = getattr(self.camera, "renders_backend_state", False)
        with self.runner.tick_lock:
            robot_state = self.backend.read_state()
            times, history = self.loop.wrench_history()
            frame = self.camera.read() if self.camera is not None and renders_backend_state else None
        window = self.observe_window(times, history)
        if self.camera is not None and not renders_backend_state:  # the phone: no need to hold the ticks
            frame = self.camera.read()
        state = np.empty(STATE_DIM, dtype=np.float32)
        state[:9] = matrix_to_pose9(robot_state.world_T_tcp)
        state[9] = robot_state.gripper_width_m
        state[10:22] = history[-1] if len(history) else 0.0
        observation = {
            "state": state,
            "joints": np.asarray(robot_state.joint_positions_rad, dtype=np.float32),
            "wrench_window": window,
            "time_s": np.float64(robot_state.time_s),
        }
        if frame is not None:
            observation["rgb"], observation["depth_m"] = frame
        return observation

    def timing(self) -> dict[str, float]:
        """Achieved control rate and lateness (backend clock; and wall clock when paced)."""
        out = {"control_rate_hz": self.loop.timing.achieved_rate_hz, "worst_lateness_s": self.loop.timing.worst_lateness_s}
        if self.runner.rate is not None:
            percentiles = self.runner.rate.lateness_percentiles_s()
            out.update({"wall_rate_hz": self.runner.rate.achieved_rate_hz, "wall_lateness_p50_s": percentiles[50.0],
                        "wall_lateness_p99_s": percentiles[99.0], "wall_missed_ticks": float(self.runner.rate.missed_ticks)})
        return out
