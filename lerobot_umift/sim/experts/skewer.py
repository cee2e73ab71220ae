"""A compliant scripted expert for zucchini skewering, through the 21-D ACP action.

Phases: squeeze the handed-over slice up to a grasp-force target (drawn per episode) BEFORE
any load, carry it stiffly over the spike, lower it until it almost touches the tip, then push
with a LOW stiffness along the approach axis and the virtual target below the reference
(force = k x offset, as ACP encodes it) until the slice has slid fully down. The reference
follows the measured TCP a few mm ahead, so the push force stays near its target before and
after the skin breaks (no force spike when the resistance drops). The aim at the slice centre
carries a few mm of per-episode error, as a human demonstration would.

``grasp_force_override_n`` replaces the force target (0 = a fixed position-only grasp at the
same width target), the discrimination check of :mod:`lerobot_umift.sim.discrimination`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_umift.control.stiffness import K_MAX_N_PER_M
from lerobot_umift.geometry import make_transform
from lerobot_umift.sim.env import acp_action
from lerobot_umift.sim.experts.base import ScriptedExpert, check_non_negative, check_positive, check_ranges
from lerobot_umift.sim.experts.motion import move_towards

REFERENCE_LEAD_M = 0.003  # how far the pushing reference may run ahead of the measured TCP
GRASP_SETTLE_STEPS = 4


@dataclass(frozen=True)
class SkewerExpertConfig:
    """Ranges the expert draws from each episode.

    Args:
        grasp_force_range_n: grasp-force target (the slice needs about 2 x 0.8 x f > puncture force).
        push_margin_range_n: push force above the scenario's puncture force (negative: below it).
        push_stiffness_range_n_per_m: compliant stiffness along the approach while pushing.
        aim_error_m: half range of the per-episode aim error at the slice centre.
        aim_offset_m: a fixed aim offset (world x, y) added to it (off-centre pushes load the grasp in torsion).
        speed_m_s: free-space speed; push_speed_m_s: how fast the reference leads while pushing.
        grasp_force_override_n: if set, the grasp-force target of every action (0: position-only grasp).
    """

    grasp_force_range_n: tuple[float, float] = (16.0, 20.0)
    push_margin_range_n: tuple[float, float] = (5.0, 8.0)
    push_stiffness_range_n_per_m: tuple[float, float] = (500.0, 900.0)
    aim_error_m: float = 0.002
    aim_offset_m: tuple[float, float] = (0.0, 0.0)
    speed_m_s: float = 0.12
    push_speed_m_s: float = 0.03
    grasp_force_override_n: float | None = None

    def __post_init__(self) -> None:
        check_ranges(self, ("grasp_force_range_n", "push_stiffness_range_n_per_m"))
        check_ranges(self, ("push_margin_range_n",), floor=-np.inf)  # a negative margin pushes below the puncture force
        check_positive(self, ("speed_m_s", "push_speed_m_s"))
        check_non_negative(self, ("aim_error_m",))
        if self.grasp_force_override_n is not None and self.grasp_force_override_n < 0:
            raise ValueError(f"SkewerExpertConfig.grasp_force_override_n must be >= 0 or None, got {self.grasp_force_override_n}")


class SkewerExpert(ScriptedExpert):
    """Call :meth:`reset` after ``env.reset``, then :meth:`act` once per step (seeding: :class:`ScriptedExpert`)."""

    config_class = SkewerExpertConfig
    config: SkewerExpertConfig

    def reset(self, env, seed: int | None = None) -> None:
        """Draw this episode's forces and aim error; start from the robot's pose; with ``seed``, the draws are that seed's alone."""
        state = self.start_episode(env, seed, "grasp")
        c = self.config
        self.grasp_force_n = float(self.rng.uniform(*c.grasp_force_range_n))
        self.push_force_n = state["puncture_force_n"] + float(self.rng.uniform(*c.push_margin_range_n))
        self.push_k = float(self.rng.uniform(*c.push_stiffness_range_n_per_m))
        self.aim_error = self.rng.uniform(-c.aim_error_m, c.aim_error_m, 2) + np.asarray(c.aim_offset_m, dtype=float)
        self.width_m = 2 * state["slice_radius_m"] - 0.002  # just inside the slice: the force term sets the squeeze
        self.grasp_target_n = self.grasp_force_n if c.grasp_force_override_n is None else c.grasp_force_override_n
        self.tcp_T_slice: np.ndarray | None = None

    def _goal_for_slice_bottom(self, state, height_above_tip_m: float) -> np.ndarray:
        """The TCP pose that puts the slice's centre over the tip (plus aim error), its bottom ``height`` above it."""
        tip = state["spike_tip_m"]
        centre = np.array([tip[0] + self.aim_error[0], tip[1] + self.aim_error[1], tip[2] + height_above_tip_m + 0.5 * state["slice_thickness_m"]])
        world_R_tcp = self.reference[:3, :3]
        tcp_p_slice = self.tcp_T_slice[:3, 3]
        return make_transform(world_R_tcp, centre - world_R_tcp @ tcp_p_slice)

    def act(self, observation=None) -> np.ndarray:
        """The next 21-D action."""
        state = self.env.privileged_state()
        self.phase_steps += 1
        phase = self.phase
        if phase == "grasp":
            if state["handed_over"] and state["grasp_force_n"] > 0.8 * self.grasp_target_n and self.phase_steps > GRASP_SETTLE_STEPS:
                self.next_phase("carry")
            elif self.phase_steps > 15:  # the position-only grasp never reaches a force target: go anyway
                self.next_phase("carry")
        if self.phase == "carry":
            if self.tcp_T_slice is None:
                self.tcp_T_slice = np.linalg.inv(state["world_T_tcp"]) @ state["world_T_slice"]
            goal = self._goal_for_slice_bottom(state, 0.012)
            self.reference, arrived = move_towards(self.reference, goal, self.config.speed_m_s * self.dt_s)
            if arrived:
                self.next_phase("lower")
        elif self.phase == "lower":
            goal = self._goal_for_slice_bottom(state, 0.002)
            self.reference, arrived = move_towards(self.reference, goal, 0.03 * self.dt_s)
            if arrived:
                self.next_phase("push")
        elif self.phase == "push":
            return self._push(state)
        return acp_action(self.reference, self.reference, K_MAX_N_PER_M, self.width_m, self.grasp_target_n)

    def _push(self, state) -> np.ndarray:
        down = np.array([0.0, 0.0, -1.0])
        goal = self._goal_for_slice_bottom(state, -(state["needed_penetration_m"] + 0.004))
        measured_z = float(state["world_T_tcp"][2, 3])
        lead_z = max(goal[2, 3], measured_z - REFERENCE_LEAD_M)
        next_z = max(self.reference[2, 3] - self.config.push_speed_m_s * self.dt_s, lead_z)
        self.reference = make_transform(self.reference[:3, :3], [self.reference[0, 3], self.reference[1, 3], next_z])
        ramp = min(1.0, self.phase_steps / 4)
        virtual = self.reference.copy()
        virtual[:3, 3] += down * (ramp * self.push_force_n / self.push_k)
        return acp_action(self.reference, virtual, self.push_k, self.width_m, self.grasp_target_n)
