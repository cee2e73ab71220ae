"""A compliant scripted expert for bayonet bulb insertion (haptic search), through the 21-D ACP action.

The expert knows where the socket is in the plane but not its height exactly (a per-episode
estimate error of a few mm, as a vision estimate would have) and not the slot angle. Its
reference trajectory is planned from that estimate; every phase change is triggered by what it
measures (the TCP dropping, the pins clearing the collar):

1. squeeze the handed-over bulb to a grasp-force target;
2. carry it over the socket (with ``align_first``: sideways at its height until it is over the socket,
   slowly, then straight down, as a person lines a bulb up by eye before lowering it);
3. search: press lightly (low stiffness along the approach, virtual target below the planned
   contact) while turning in +yaw until the pins drop into the slots;
4. push with more than the seat force until the pins are below the collar;
5. twist by the bayonet's lock angle while still pushing;
6. ease off to a light press: the spring lifts the pins into the notches and the bulb lights.

With ``stiff=True`` the same plan runs through stiff position control (the DP baseline's
controller): each press force becomes a position offset ``F / k_stiff`` below the planned
(estimated) height, tracked with the stiff gains, so the height error turns into a lost
contact, a search that never feels the drop, too little spring compression or too much force.
:mod:`lerobot_umift.sim.discrimination` also replays the expert's recorded trajectory stiffly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_umift.control.stiffness import K_MAX_N_PER_M, STIFF_TRANSLATION_N_PER_M
from lerobot_umift.geometry import make_transform
from lerobot_umift.geometry.se3 import rot_z
from lerobot_umift.sim.env import acp_action
from lerobot_umift.sim.experts.base import ScriptedExpert, check_non_negative, check_positive, check_ranges
from lerobot_umift.sim.experts.motion import move_towards
from lerobot_umift.sim.tasks.bulb import CLEAR_DEPTH_M, LOCK_DEG, PIN_HEIGHT_M, PIN_RADIUS_M, SEATED_DEPTH_M

_DROP_M = 0.004  # the TCP fell this far during the search: the pins are in the slots
# from pins-on-the-collar-top to pins-below-the-collar (plus 0.5 mm): the push is felt as this drop
_CLEAR_DROP_M = CLEAR_DEPTH_M - (PIN_HEIGHT_M - PIN_RADIUS_M) + 0.0005


@dataclass(frozen=True)
class BulbExpertConfig:
    """Ranges the expert draws from each episode.

    Args:
        grasp_force_range_n: grasp-force target (below the 50 N grasp-axis limit).
        search_force_n: press force during the search.
        push_force_range_n: push force to clear the collar (above every scenario's seat force).
        release_force_n: light press after the twist (below the seated spring force).
        stiffness_n_per_m: compliant stiffness along the approach axis.
        height_error_m: half range of the per-episode error of the socket height estimate.
        search_speed_deg_s, twist_speed_deg_s: yaw rates.
        speed_m_s: carry speed.
        align_first: line the bulb up over the socket at its starting height before coming down, at
            ``align_speed_m_s``; off, the carry goes straight to the point above the socket.
        stiff: press by position offsets under stiff control instead of compliance (discrimination check).
    """

    grasp_force_range_n: tuple[float, float] = (22.0, 28.0)
    search_force_n: float = 5.0
    push_force_range_n: tuple[float, float] = (23.0, 26.0)
    release_force_n: float = 2.0
    stiffness_n_per_m: float = 300.0
    height_error_m: float = 0.003
    search_speed_deg_s: float = 20.0
    twist_speed_deg_s: float = 25.0
    speed_m_s: float = 0.1
    align_first: bool = False
    align_speed_m_s: float = 0.02
    stiff: bool = False

    def __post_init__(self) -> None:
        check_ranges(self, ("grasp_force_range_n", "push_force_range_n"))
        check_positive(self, ("search_force_n", "release_force_n", "stiffness_n_per_m", "search_speed_deg_s", "twist_speed_deg_s",
                              "speed_m_s", "align_speed_m_s"))
        check_non_negative(self, ("height_error_m",))


class BulbExpert(ScriptedExpert):
    """Call :meth:`reset` after ``env.reset``, then :meth:`act` once per step (seeding: :class:`ScriptedExpert`)."""

    config_class = BulbExpertConfig
    config: BulbExpertConfig

    def reset(self, env, seed: int | None = None) -> None:
        """Draw the forces and the height-estimate error; start from the robot's pose; with ``seed``, the draws are that seed's alone."""
        state = self.start_episode(env, seed, "grasp")
        c = self.config
        self.grasp_force_n = float(self.rng.uniform(*c.grasp_force_range_n))
        self.push_force_n = float(self.rng.uniform(*c.push_force_range_n))
        self.collar_z_estimate = float(state["collar_top_m"][2] + self.rng.uniform(-c.height_error_m, c.height_error_m))
        self.width_m = state["grip_width_m"] - 0.002
        self.tcp_T_bulb: np.ndarray | None = None
        self.search_start_z: float | None = None
        self.twisted_deg = 0.0

    def _tcp_for_bottom(self, bottom_z: float) -> np.ndarray:
        """The TCP pose (current reference yaw) that puts the bulb's base bottom on the socket axis at ``bottom_z``."""
        centre = np.array([self.socket_xy[0], self.socket_xy[1], bottom_z])
        world_R_tcp = self.reference[:3, :3]
        return make_transform(world_R_tcp, centre - world_R_tcp @ self.tcp_T_bulb[:3, 3])

    def _measured_bottom_z(self, state) -> float:
        return float((state["world_T_tcp"] @ self.tcp_T_bulb)[2, 3])

    def _action(self, force_n: float) -> np.ndarray:
        """Press with ``force_n`` along world -z through the virtual target (or stiffly, without it)."""
        if force_n <= 0:
            return acp_action(self.reference, self.reference, K_MAX_N_PER_M, self.width_m, self.grasp_force_n)
        if self.config.stiff:
            # a position controller presses by commanding the tool below the surface it expects
            target = self.reference.copy()
            target[2, 3] -= force_n / STIFF_TRANSLATION_N_PER_M
            return acp_action(target, target, K_MAX_N_PER_M, self.width_m, self.grasp_force_n)
        k = self.config.stiffness_n_per_m
        virtual = self.reference.copy()
        virtual[2, 3] -= force_n / k
        return acp_action(self.reference, virtual, k, self.width_m, self.grasp_force_n)

    def _turn(self, degrees: float) -> None:
        self.reference = make_transform(rot_z(math.radians(degrees)) @ self.reference[:3, :3], self.reference[:3, 3])

    def act(self, observation=None) -> np.ndarray:
        """The next 21-D action."""
        c = self.config
        state = self.env.privileged_state()
        self.phase_steps += 1
        if self.phase == "grasp":
            if state["handed_over"] and state["grasp_force_n"] > 0.8 * self.grasp_force_n and self.phase_steps > 3:
                self.tcp_T_bulb = np.linalg.inv(state["world_T_tcp"]) @ state["world_T_bulb"]
                self.socket_xy = state["collar_top_m"][:2].copy()
                self.next_phase("align" if c.align_first else "carry")
            return self._action(0.0)
        # planned heights of the base bottom, from the estimated collar top
        landing = self.collar_z_estimate - (PIN_HEIGHT_M - PIN_RADIUS_M)  # pins resting on the collar top
        if self.phase == "align":
            over_socket = self._tcp_for_bottom(0.0)  # its x, y do not depend on the height given
            over_socket[2, 3] = self.reference[2, 3]  # sideways only
            self.reference, arrived = move_towards(self.reference, over_socket, c.align_speed_m_s * self.dt_s)
            if arrived:
                self.next_phase("carry")
            return self._action(0.0)
        if self.phase == "carry":
            self.reference, arrived = move_towards(self.reference, self._tcp_for_bottom(landing + 0.015), c.speed_m_s * self.dt_s)
            if arrived:
                self.next_phase("approach")
            return self._action(0.0)
        if self.phase == "approach":
            self.reference, arrived = move_towards(self.reference, self._tcp_for_bottom(landing + 0.003), 0.03 * self.dt_s)
            if arrived:
                self.next_phase("search")
            return self._action(0.0)
        if self.phase == "search":
            self.reference = self._tcp_for_bottom(landing)
            if self.phase_steps == 3:
                self.search_start_z = self._measured_bottom_z(state)
            if self.phase_steps > 3:
                if self._measured_bottom_z(state) < self.search_start_z - _DROP_M:
                    self.next_phase("push")
                    return self._action(c.search_force_n)
                self._turn(c.search_speed_deg_s * self.dt_s)
            return self._action(c.search_force_n)
        if self.phase == "push":
            self.reference = self._tcp_for_bottom(self.collar_z_estimate - CLEAR_DEPTH_M - 0.001)
            if self._measured_bottom_z(state) < self.search_start_z - _CLEAR_DROP_M and self.phase_steps > 2:
                self.next_phase("twist")
            elif self.phase_steps > 25:
                self.next_phase("twist")  # as far as it goes
            return self._action(self.push_force_n)
        if self.phase == "twist":
            step = min(c.twist_speed_deg_s * self.dt_s, LOCK_DEG - self.twisted_deg)
            if step > 0:
                self._turn(step)
                self.twisted_deg += step
            elif self.phase_steps > 2:
                self.next_phase("release")
            return self._action(self.push_force_n)
        # release: ease off; the spring lifts the pins into the notches
        self.reference = self._tcp_for_bottom(self.collar_z_estimate - SEATED_DEPTH_M)
        return self._action(c.release_force_n)
