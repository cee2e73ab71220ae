"""A compliant scripted expert for whiteboard wiping, driving the 21-D ACP action from privileged state.

Phases: hover over the eraser, descend, close with a grasp-force target, lift, carry it over
the board beside the ink, descend, press with a LOW stiffness along the approach axis and a
virtual target below the surface (force = k x offset, as ACP encodes it), stroke across the
ink and back, repeat on the remaining ink. Free-space motion uses the stiff ``k_max`` with the
virtual target on the reference, so the labels a dataset derives from these demonstrations
carry real stiffness and force changes. Grasp force, press force, press stiffness and speeds
are drawn per episode from the expert's own ``rng``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_umift.control.stiffness import K_MAX_N_PER_M
from lerobot_umift.geometry import log_so3, make_transform
from lerobot_umift.geometry.se3 import exp_so3, rot_z
from lerobot_umift.sim.env import acp_action
from lerobot_umift.sim.experts.base import ScriptedExpert, check_positive, check_ranges

PRESS_RAMP_STEPS = 6
_DOWN = np.diag([1.0, -1.0, -1.0])  # TCP approach along -z, grasp axis along -y world


@dataclass(frozen=True)
class WipeExpertConfig:
    """Ranges the expert draws from each episode.

    Args:
        grasp_force_range_n: grasp-force target (a weak grasp below ~5 N slips under wiping).
        press_force_range_n: felt-on-board force the virtual offset asks for.
        press_stiffness_range_n_per_m: compliant stiffness while pressing.
        speed_range_m_s: free-space and stroke speed of the reference.
        hover_m: height above the grasp point that the descent onto the eraser starts from.
    """

    grasp_force_range_n: tuple[float, float] = (12.0, 18.0)
    press_force_range_n: tuple[float, float] = (8.0, 12.0)
    press_stiffness_range_n_per_m: tuple[float, float] = (300.0, 600.0)
    speed_range_m_s: tuple[float, float] = (0.12, 0.18)
    hover_m: float = 0.08

    def __post_init__(self) -> None:
        check_ranges(self, ("grasp_force_range_n", "press_force_range_n", "press_stiffness_range_n_per_m", "speed_range_m_s"))
        if not self.speed_range_m_s[0] > 0:
            raise ValueError(f"WipeExpertConfig.speed_range_m_s must be positive speeds, got {self.speed_range_m_s}")
        check_positive(self, ("hover_m",))


class WipeExpert(ScriptedExpert):
    """Call :meth:`reset` after ``env.reset``, then :meth:`act` once per step (seeding: :class:`ScriptedExpert`)."""

    config_class = WipeExpertConfig
    config: WipeExpertConfig

    def reset(self, env, seed: int | None = None) -> None:
        """Draw this episode's forces/speeds and start from the robot's pose; with ``seed``, the draws are that seed's alone."""
        self.start_episode(env, seed, "approach")
        c = self.config
        self.grasp_force_n = float(self.rng.uniform(*c.grasp_force_range_n))
        self.press_force_n = float(self.rng.uniform(*c.press_force_range_n))
        self.press_k = float(self.rng.uniform(*c.press_stiffness_range_n_per_m))
        self.speed_m_s = float(self.rng.uniform(*c.speed_range_m_s))
        self.width_m = 0.08
        self.grasp_target_n = 0.0
        self.grasp_offset_m = None  # TCP height above the felt bottom once grasped
        self.stroke_sign = -1.0
        self.strokes = 0
        self.lane_x = None

    # ---- motion helpers ----
    def _move_towards(self, goal: np.ndarray, speed_m_s: float | None = None) -> bool:
        """Advance the reference towards ``goal`` at the phase speed; True when there."""
        step = (speed_m_s or self.speed_m_s) * self.dt_s
        delta = goal[:3, 3] - self.reference[:3, 3]
        distance = float(np.linalg.norm(delta))
        position = goal[:3, 3] if distance <= step else self.reference[:3, 3] + delta * (step / distance)
        omega = log_so3(self.reference[:3, :3].T @ goal[:3, :3])
        angle = float(np.linalg.norm(omega))
        max_angle = 0.6 * self.dt_s * 5
        rotation = goal[:3, :3] if angle <= max_angle else self.reference[:3, :3] @ exp_so3(omega * (max_angle / angle))
        self.reference = make_transform(rotation, position)
        return distance <= step and angle <= max_angle

    def _stiff_action(self) -> np.ndarray:
        return acp_action(self.reference, self.reference, K_MAX_N_PER_M, self.width_m, self.grasp_target_n)

    # ---- policy ----
    def act(self, observation=None) -> np.ndarray:
        """The next 21-D action."""
        state = self.env.privileged_state()
        self.phase_steps += 1
        eraser = state["world_T_eraser"]
        length, width, height = state["eraser_size_m"]
        felt = state["felt_height_m"]
        grasp_height = felt + 0.5 * (height - felt)  # pads at the holder's middle
        yaw = math.atan2(eraser[1, 0], eraser[0, 0])
        yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2  # the eraser is symmetric: pick the nearer grasp
        grasp_rotation = rot_z(yaw) @ _DOWN
        phase = self.phase

        if phase == "approach":
            self.width_m = width + 0.03
            goal = make_transform(grasp_rotation, eraser[:3, 3] + [0.0, 0.0, grasp_height + self.config.hover_m])
            if self._move_towards(goal):
                self.next_phase("descend")
        elif phase == "descend":
            goal = make_transform(grasp_rotation, eraser[:3, 3] + [0.0, 0.0, grasp_height])
            if self._move_towards(goal, 0.08) and self.phase_steps > 3:
                self.next_phase("grasp")
        elif phase == "grasp":
            # width target just inside the eraser: the force term then sets the squeeze (SPEC 4 grasp law)
            self.width_m = max(width - 0.002, 0.0)
            self.grasp_target_n = self.grasp_force_n
            if state["grasp_force_n"] > 0.8 * self.grasp_force_n and self.phase_steps > 5:
                self.next_phase("lift")
        elif phase == "lift":
            goal = make_transform(self.reference[:3, :3], self.reference[:3, 3] * [1, 1, 0] + [0, 0, state["table_top_z_m"] + 0.12])
            if self._move_towards(goal, 0.1):
                self.grasp_offset_m = float(state["world_T_tcp"][2, 3] - eraser[2, 3])
                self.next_phase("transfer")
        elif phase in ("transfer", "lower", "press", "stroke"):
            return self._wipe(state, width, phase)
        return self._stiff_action()

    def _lane(self, state) -> tuple[float, float, float]:
        bounds = state["ink_bounds_xy_m"]
        board = state["board_center_xy_m"]
        if bounds is None:
            return float(board[0]), float(board[1]) + 0.05, float(board[1]) - 0.05
        return 0.5 * (bounds[0] + bounds[1]), bounds[2], bounds[3]

    def _wipe(self, state, width: float, phase: str) -> np.ndarray:
        offset = self.grasp_offset_m if self.grasp_offset_m is not None else 0.02
        contact_z = state["board_surface_z_m"] + offset
        if self.lane_x is None or phase == "transfer":
            self.lane_x, self.ink_y_min, self.ink_y_max = self._lane(state)
        margin = 0.5 * width + 0.015
        start_y = self.ink_y_max + margin
        end_y = self.ink_y_min - margin
        down = np.array([0.0, 0.0, -1.0])
        if phase == "transfer":
            goal = make_transform(_DOWN, [self.lane_x, start_y, contact_z + 0.04])
            if self._move_towards(goal):
                self.next_phase("lower")
            return self._stiff_action()
        if phase == "lower":
            goal = make_transform(_DOWN, [self.lane_x, start_y, contact_z + 0.003])
            if self._move_towards(goal, 0.05):
                self.next_phase("press")
            return self._stiff_action()
        # press / stroke: compliant along the approach axis, virtual target below the surface; the
        # offset ramps in over PRESS_RAMP_STEPS so the light virtual mass does not slam the board
        self.reference = make_transform(_DOWN, [self.reference[0, 3], self.reference[1, 3], contact_z])
        ramp = min(1.0, self.phase_steps / PRESS_RAMP_STEPS) if phase == "press" else 1.0
        virtual = self.reference.copy()
        virtual[:3, 3] += down * (ramp * self.press_force_n / self.press_k)
        if phase == "press":
            if self.phase_steps >= PRESS_RAMP_STEPS + 2:
                self.next_phase("stroke")
        else:
            target_y = end_y if self.stroke_sign < 0 else start_y
            goal = make_transform(_DOWN, [self.lane_x, target_y, contact_z])
            if self._move_towards(goal, 0.7 * self.speed_m_s):
                self.strokes += 1
                self.stroke_sign = -self.stroke_sign
                remaining = self._lane(state)
                if state["ink_bounds_xy_m"] is not None:
                    self.lane_x = remaining[0]
            virtual = self.reference.copy()
            virtual[:3, 3] += down * (self.press_force_n / self.press_k)
        return acp_action(self.reference, virtual, self.press_k, self.width_m, self.grasp_target_n)


def run_episode(
    env, expert: ScriptedExpert, seed: int, frames: list | None = None, max_steps: int | None = None, infos: list | None = None
) -> dict:
    """Roll one expert episode (up to the env's limit or ``max_steps``); returns the final info plus ``steps`` and
    ``terminated`` (the env ended it, rather than the step limit). ``frames`` and ``infos``, when given, get
    each step's render and ``info`` appended."""
    observation, info = env.reset(seed=seed)
    expert.reset(env, seed=seed)
    if frames is not None:
        frames.append(env.render())
    spec = getattr(env, "spec", None)
    limit = spec.max_episode_steps if spec is not None and spec.max_episode_steps else env.unwrapped.task_impl.max_episode_steps
    limit = min(limit, max_steps) if max_steps else limit
    steps, terminated = 0, False
    for steps in range(1, limit + 1):
        observation, reward, terminated, truncated, info = env.step(expert.act(observation))
        if frames is not None:
            frames.append(env.render())
        if infos is not None:
            infos.append(info)
        if terminated or truncated:
            break
    return {**info, "steps": steps, "terminated": bool(terminated)}
