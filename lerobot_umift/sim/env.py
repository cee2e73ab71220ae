"""The Gymnasium env family ``gym_umift/<Task>-v0``: one env step = one policy step with the controllers inside.

Each :meth:`UmiftEnv.step` turns the action into controller targets
(:func:`lerobot_umift.control.targets.action_to_targets`), then runs the same 500 Hz
:class:`~lerobot_umift.control.loop.ComplianceLoop` (admittance + 30 Hz grasp force + safety) that
drives the real arm, for ``500 / fps`` ticks on the MuJoCo backend. The targets move from the
previous action's to the new one over the step, the reference, stiffness and spring force as one
pair (the deployed robot schedules its targets in time the same way), so a 10 Hz policy neither
rings the stiff axes nor scales the force it holds when its stiffness changes.

Observations are what recorded datasets hold (SPEC 8, ``lerobot_umift.features``):
``pixels["rgb"]`` uint8 (H, W, 3) from the wrist camera; ``depth`` float32 (H, W, 1) in
millimetres (LeRobot's default ``depth_output_unit``; the env processor moves it into
``observation.images.depth``); ``agent_pos`` the 22-D state (TCP pose9, width, left and right
wrench); ``wrench_window`` (32, 12), the last 32 samples of each finger at stride 4 of the
360 Hz stream, oldest first.

Actions: the 21-D absolute ACP action (default) or, with ``action_mode="position"``, the 10-D
pose9 + width action of the DP baseline (stiff tracking, no grasp-force regulation). A NaN or
wrong-shaped action raises :class:`~lerobot_umift.control.targets.InvalidActionError`; a
stiffness outside ``[k_min, k_max]`` is clipped and counted in ``info["stiffness_clamped"]``.
A safety stop ends the episode with ``info["safety_event"]``; diverged physics ends it with
``info["failure"] = "physics_unstable"``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np

from lerobot_umift.control.admittance import AdmittanceConfig
from lerobot_umift.control.loop import ComplianceLoop, ComplianceLoopConfig
from lerobot_umift.control.runner import ControlRunner
from lerobot_umift.control.safety import SafetyThresholdExceeded
from lerobot_umift.control.targets import ControlTargets, InvalidActionError, action_to_targets, position_action_to_targets
from lerobot_umift.features import (
    ACP_ACTION_DIM,
    ACP_ACTION_SLICES,
    POSITION_ACTION_DIM,
    STATE_DIM,
    WRENCH_SAMPLE_RATE_HZ,
    WRENCH_WINDOW_LENGTH,
    WRENCH_WINDOW_STRIDE,
)
from lerobot_umift.geometry import matrix_to_pose9
from lerobot_umift.recording.alignment import wrench_window
from lerobot_umift.sim.backend import MujocoBackend, MujocoBackendConfig, PhysicsDivergedError, SimSensorConfig
from lerobot_umift.sim.renderer import CameraRenderer
from lerobot_umift.sim.robot_model import CAMERA_NAME, RobotModelConfig
from lerobot_umift.sim.scene import SCENE_CAMERA_NAME
from lerobot_umift.sim.scenes_wild import apply_scene, build_scene, merge_fragments
from lerobot_umift.sim.simulation import Simulation
from lerobot_umift.sim.tasks.base import UnknownNameError, task_class

ACTION_MODES = ("acp", "position")
# The public virtual dynamics (0.2 kg, 5 N·s/m; SPEC 4) rely on servoL's smoothing (lookahead
# 0.1 s) and on soft printed fingers; against the simulated servo -> compliant pad -> board chain
# they bounce on contact (the pads pressed on the board oscillate between 0 and 26 N). Measured
# with the wipe expert over seeds 0-9: 0.5 kg / 40 N·s/m 9/10, 0.5 kg / 80 N·s/m 7/10, 1 kg /
# 120 N·s/m 10/10 with a press-force std of about 2 N. Rotation keeps the public values.
SIM_ADMITTANCE = AdmittanceConfig(inertia=(1.0, 1.0, 1.0, 0.001, 0.001, 0.001), damping=(120.0, 120.0, 120.0, 0.3, 0.3, 0.3))
CONTROL_RATE_HZ = 500.0
TARGET_UPDATE_TICKS = 5  # the interpolated virtual target advances at 100 Hz (cheaper than every tick, as smooth)
# Nominal start joints (elbow up, wrist down) that the start-pose IK begins from.
_HOME_QPOS = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])


def _action_space(action_mode: str) -> gym.spaces.Box:
    """Bounds wide enough for any reachable command; the controllers clip further."""
    pose_low = np.array([-1.5, -1.5, -1.0] + [-1.0] * 6, dtype=np.float32)
    pose_high = np.array([1.5, 1.5, 1.5] + [1.0] * 6, dtype=np.float32)
    if action_mode == "position":
        return gym.spaces.Box(np.append(pose_low, 0.0).astype(np.float32), np.append(pose_high, 0.11).astype(np.float32), dtype=np.float32)
    low = np.concatenate([pose_low, pose_low, [0.0, 0.0, 0.0]]).astype(np.float32)
    high = np.concatenate([pose_high, pose_high, [10_000.0, 0.11, 80.0]]).astype(np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


class UmiftEnv(gym.Env):
    """A UMI-FT task on the simulated UR5e + WSG50 + CoinFT fingers.

    Args:
        task: registered task name (``WhiteboardWipe-v0``).
        scenario: one of the task's scenarios (default: its first, ``normal``).
        action_mode: ``"acp"`` (21-D) or ``"position"`` (10-D).
        fps: policy rate; ``500 / fps`` control ticks per step (10 Hz -> 50).
        observation_height, observation_width: wrist camera image size (224 default, 96 on CPU).
        visualization_height, visualization_width: :meth:`render` frame size (scene camera).
        render_mode: only ``"rgb_array"``.
        cameras: False skips rendering the observation images (zeros), for physics-only use.
        sensor_noise: CoinFT-like noise and latency on the finger wrenches (SPEC 2).
        wrench_rate_hz: finger wrench sampling rate (CoinFT 360 Hz; the window stride assumes it).
        interpolate_targets: ramp the targets in over the step (the reference, stiffness and spring force
            as one pair, see :func:`~lerobot_umift.control.targets.blend_targets`) instead of jumping.
        loop_config: compliance loop settings (default: SPEC 4 with :data:`SIM_ADMITTANCE`; the task's safety thresholds
            replace ``loop_config.safety`` unless ``keep_loop_safety``).
        scene: surroundings (:mod:`lerobot_umift.sim.scenes_wild`): ``lab`` (default), ``wild_00`` .. ``wild_14``
            (training), ``wild_test`` (held out); changes only what the cameras see.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task: str = "WhiteboardWipe-v0",
        scenario: str | None = None,
        action_mode: str = "acp",
        fps: int = 10,
        observation_height: int = 224,
        observation_width: int = 224,
        visualization_height: int = 360,
        visualization_width: int = 480,
        render_mode: str | None = "rgb_array",
        cameras: bool = True,
        sensor_noise: bool = False,
        wrench_rate_hz: float = WRENCH_SAMPLE_RATE_HZ,
        interpolate_targets: bool = True,
        loop_config: ComplianceLoopConfig | None = None,
        keep_loop_safety: bool = False,
        robot_config: RobotModelConfig | None = None,
        scene: str = "lab",
    ) -> None:
        super().__init__()
        if action_mode not in ACTION_MODES:
            raise UnknownNameError(f"unknown action_mode {action_mode!r}; valid: {', '.join(ACTION_MODES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' (or None), got {render_mode!r}")
        if fps <= 0 or CONTROL_RATE_HZ % fps:
            raise ValueError(f"fps must divide the 500 Hz control rate (e.g. 10, 20, 50), got {fps}")
        self.task_impl = task_class(task)(scenario)
        self.task_name = task
        self.scenario = self.task_impl.scenario
        self.action_mode = action_mode
        self.fps = fps
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": fps}
        self.ticks_per_step = int(CONTROL_RATE_HZ // fps)
        self.interpolate_targets = interpolate_targets
        self.observation_size = (observation_height, observation_width)
        self.visualization_size = (visualization_height, visualization_width)
        self.cameras = cameras
        offscreen = (max(observation_width, visualization_width, 640), max(observation_height, visualization_height, 480))
        self.scene = build_scene(scene)
        self.sim = Simulation(merge_fragments(self.task_impl.fragment(), self.scene.fragment), robot_config, offscreen_size=offscreen)
        apply_scene(self.sim.model, self.scene)
        self.task_impl.bind(self.sim)
        sensors = SimSensorConfig.coinft_like() if sensor_noise else SimSensorConfig()
        sensors = dataclasses.replace(sensors, sample_rate_hz=wrench_rate_hz)
        self.backend = MujocoBackend(self.sim, MujocoBackendConfig(sensors=sensors))
        self.backend.connect()
        base_loop = loop_config or ComplianceLoopConfig(admittance=SIM_ADMITTANCE)
        if not keep_loop_safety:
            base_loop = dataclasses.replace(base_loop, safety=self.task_impl.safety)
        self.loop_config = dataclasses.replace(base_loop, geometry=self.backend.finger_geometry)
        self.loop: ComplianceLoop | None = None
        self._obs_renderer: CameraRenderer | None = None
        self._viz_renderer: CameraRenderer | None = None
        self._home_qpos = _HOME_QPOS.copy()

        h, w = self.observation_size
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Dict({"rgb": gym.spaces.Box(0, 255, (h, w, 3), dtype=np.uint8)}),
                "depth": gym.spaces.Box(0.0, np.inf, (h, w, 1), dtype=np.float32),
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float32),
                "wrench_window": gym.spaces.Box(-np.inf, np.inf, (WRENCH_WINDOW_LENGTH, 12), dtype=np.float32),
            }
        )
        self.action_space = _action_space(action_mode)
        self._targets: ControlTargets | None = None
        self._diverged = False
        self._episode_info: dict[str, Any] = {}

    # ---- LeRobot / language conditioning ----
    @property
    def task_description(self) -> str:
        """The task in words (LeRobot passes it to language-conditioned policies)."""
        return self.task_impl.description

    @property
    def task(self) -> str:
        """Same as :attr:`task_description` (LeRobot falls back to ``task``)."""
        return self.task_impl.description

    # ---- gym API ----
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; everything random comes from ``seed`` (the same seed gives the same episode)."""
        super().reset(seed=seed)
        import mujoco

        sim = self.sim
        mujoco.mj_resetData(sim.model, sim.data)
        start = self.task_impl.reset(sim, self.np_random)
        sim.forward()
        qpos = self.backend.solve_arm_ik(start.world_T_tcp, self._home_qpos)
        self.backend._rng = np.random.default_rng(int(self.np_random.integers(2**32)))
        self.backend.reset(qpos, start.gripper_width_m)
        self.loop = ComplianceLoop(self.backend, self.loop_config)
        self.runner = ControlRunner(self.loop, "lockstep", ramp_update_ticks=TARGET_UPDATE_TICKS)
        self.runner.start()
        self._targets = self.loop.targets
        self.task_impl.after_settle(sim)
        self._diverged = False
        self._episode_info = {"stiffness_clamped": 0, "safety_event": "", "failure": ""}
        observation = self._observation()
        return observation, self._info(self.task_impl.evaluate(sim).info, is_success=False)

    def _targets_from_action(self, action) -> ControlTargets:
        values = np.asarray(action, dtype=float)
        if self.action_mode == "position":
            if values.shape == (ACP_ACTION_DIM,):
                raise InvalidActionError(
                    f"this env takes the {POSITION_ACTION_DIM}-D position action (action_mode='position') and was given a "
                    f"{ACP_ACTION_DIM}-D ACP action, which every acp_umift policy acts with, DP included: make the env "
                    "with action_mode='acp' (lerobot-eval: drop --env.action_mode=position)"
                )
            if values.shape != (POSITION_ACTION_DIM,):
                raise InvalidActionError(f"position action must have shape ({POSITION_ACTION_DIM},), got {values.shape}")
            return position_action_to_targets(values)
        if values.shape != (ACP_ACTION_DIM,):
            raise InvalidActionError(
                f"ACP action must have shape ({ACP_ACTION_DIM},), got {values.shape}; a {POSITION_ACTION_DIM}-D position "
                "action needs action_mode='position' (lerobot-eval: --env.action_mode=position)"
            )
        targets = action_to_targets(values, clamp_stiffness=True)
        if targets.stiffness_clamped:
            self._episode_info["stiffness_clamped"] += 1
        return targets

    def step(self, action):
        """Run one policy step (``500 / fps`` control ticks) and return the gym 5-tuple."""
        if self.loop is None or self._targets is None:
            raise RuntimeError("UmiftEnv.step() before reset(): call reset(seed=...) first")
        if self._diverged:
            raise RuntimeError("the physics diverged in the previous step; call reset() before stepping again")
        targets = self._targets_from_action(action)
        previous = self._targets
        self._targets = targets
        task = self.task_impl
        safety_event = None
        try:
            # The same runner as the deployed robot: the virtual target is ramped over the step.
            self.runner.submit(targets, ramp_s=1.0 / self.fps if (self.interpolate_targets and previous is not None) else 0.0)
            self.runner.advance(1.0 / self.fps)
        except SafetyThresholdExceeded as stop:
            safety_event = stop.event
        except PhysicsDivergedError as error:
            self._diverged = True
            self._episode_info["failure"] = "physics_unstable"
            self._episode_info["failure_detail"] = str(error)
            observation = self._observation(safe=True)
            return observation, 0.0, True, False, self._info(task.evaluate(self.sim).info, is_success=False)
        status = task.evaluate(self.sim)
        terminated = status.terminated
        if safety_event is not None:
            self._episode_info["safety_event"] = safety_event.describe()
            self._episode_info["failure"] = "safety_stop"
            terminated = True
        elif status.failure:
            self._episode_info["failure"] = status.failure
        observation = self._observation()
        return observation, float(status.reward), bool(terminated), False, self._info(status.info, is_success=status.is_success)

    def _info(self, task_info: dict[str, Any], is_success: bool) -> dict[str, Any]:
        return {**task_info, **self._episode_info, "is_success": bool(is_success)}

    # ---- observations ----
    def _state_vector(self) -> np.ndarray:
        state = np.empty(STATE_DIM, dtype=np.float32)
        state[:9] = matrix_to_pose9(self.backend.tcp_pose())
        state[9] = self.backend.gripper_width_m()
        state[10:22] = self.backend.latest_wrench()
        return state

    def wrench_window(self) -> np.ndarray:
        """The last 32 samples per finger at stride 4 of the 360 Hz stream (32, 12), oldest first; padded at the start."""
        times, history = self.backend.wrench_history((WRENCH_WINDOW_LENGTH - 1) * WRENCH_WINDOW_STRIDE + 1)
        return wrench_window(times, history.reshape(-1, 12), times[-1] if len(times) else 0.0)

    def _observation(self, safe: bool = False) -> dict[str, Any]:
        h, w = self.observation_size
        if self.cameras and not safe:
            renderer = self._renderer("obs")
            self.task_impl.before_render(renderer)
            rgb, depth_m = renderer.render(self.sim.data, CAMERA_NAME, depth=True)
            depth_mm = (1000.0 * depth_m)[..., None].astype(np.float32)
        else:
            rgb = np.zeros((h, w, 3), dtype=np.uint8)
            depth_mm = np.zeros((h, w, 1), dtype=np.float32)
        state = self._state_vector()
        window = self.wrench_window()
        if safe:
            state = np.nan_to_num(state, nan=0.0, posinf=0.0, neginf=0.0)
            window = np.nan_to_num(window, nan=0.0, posinf=0.0, neginf=0.0)
        return {"pixels": {"rgb": rgb}, "depth": depth_mm, "agent_pos": state, "wrench_window": window}

    def _renderer(self, which: str) -> CameraRenderer:
        if which == "obs":
            if self._obs_renderer is None:
                self._obs_renderer = CameraRenderer(self.sim.model, *self.observation_size)
            return self._obs_renderer
        if self._viz_renderer is None:
            self._viz_renderer = CameraRenderer(self.sim.model, *self.visualization_size)
        return self._viz_renderer

    def render(self):
        """A scene-camera frame (uint8 HWC) showing the arm, the board and what is left of the drawing."""
        renderer = self._renderer("viz")
        self.task_impl.before_render(renderer)
        rgb, _ = renderer.render(self.sim.data, SCENE_CAMERA_NAME, depth=False)
        return rgb

    def privileged_state(self) -> dict[str, Any]:
        """Ground truth for scripted experts and tests, plus the robot's own state."""
        return {
            **self.task_impl.privileged_state(self.sim),
            "world_T_tcp": self.backend.tcp_pose(),
            "gripper_width_m": self.backend.gripper_width_m(),
            "grasp_force_n": float(self.loop_config.geometry.grasp_force_n(self.backend.latest_wrench()[:6], self.backend.latest_wrench()[6:])),
            "time_s": self.sim.time_s,
        }

    def close(self) -> None:
        """Free the renderers."""
        for renderer in (self._obs_renderer, self._viz_renderer):
            if renderer is not None:
                renderer.close()
        self._obs_renderer = self._viz_renderer = None


def acp_action(world_T_reference: np.ndarray, world_T_virtual: np.ndarray, stiffness_n_per_m: float, width_m: float, grasp_force_n: float) -> np.ndarray:
    """Assemble a 21-D ACP action (features order) from poses and scalars."""
    action = np.empty(ACP_ACTION_DIM, dtype=np.float32)
    action[ACP_ACTION_SLICES["reference_pose9"]] = matrix_to_pose9(world_T_reference)
    action[ACP_ACTION_SLICES["virtual_pose9"]] = matrix_to_pose9(world_T_virtual)
    action[ACP_ACTION_SLICES["stiffness"]] = stiffness_n_per_m
    action[ACP_ACTION_SLICES["gripper_width_m"]] = width_m
    action[ACP_ACTION_SLICES["grasp_force_n"]] = grasp_force_n
    return action
