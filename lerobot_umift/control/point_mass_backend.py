"""A :class:`RobotBackend` around the point-mass plant: the compliance loop's smallest real plant.

The arm is the ideal position-servoed body of :mod:`lerobot_umift.control.plant`; the gripper
integrates its velocity command within its stroke; the wall's wrench at the TCP is reported as
the left finger's sensor reading (the right reads zero), so the loop's fusion, safety checks and
timing all run for real. Time is simulated: each :meth:`wait_for_tick` advances one period.
"""

from __future__ import annotations

import numpy as np

from lerobot_umift.backends.interface import RobotState, WrenchSamples
from lerobot_umift.control.fingers import FingerGeometry
from lerobot_umift.control.plant import PointMassPlant, SpringWall
from lerobot_umift.geometry import invert, transform_wrench


class PointMassBackend:
    """Point mass + spring wall + ideal gripper, on a simulated clock."""

    def __init__(
        self,
        wall: SpringWall | None,
        world_T_start: np.ndarray,
        gripper_width_m: float = 0.05,
        geometry: FingerGeometry | None = None,
        control_period_s: float = 0.002,
        max_width_m: float = 0.11,
    ) -> None:
        self.plant = PointMassPlant(wall, world_T_start)
        self.geometry = geometry or FingerGeometry()
        self.control_period_s = control_period_s
        self.gripper_width_m = gripper_width_m
        self.max_width_m = max_width_m
        self.time_s = 0.0
        self.extra_wrench_tcp = np.zeros(6)
        self.sensor_silent = False
        self.held = False
        self._gripper_speed_m_s = 0.0
        self._pending_command: np.ndarray | None = None

    def connect(self) -> None:
        """Nothing to open."""

    def disconnect(self) -> None:
        """Nothing to close."""

    def read_state(self) -> RobotState:
        """The body pose is the TCP pose."""
        return RobotState(self.time_s, self.plant.world_T_body.copy(), np.zeros(6), self.gripper_width_m)

    def read_new_wrenches(self) -> WrenchSamples:
        """One sample per tick: the wall wrench (plus ``extra_wrench_tcp``) in the left sensor frame."""
        if self.sensor_silent:
            return WrenchSamples()
        world_R_tcp = self.plant.world_T_body[:3, :3]
        wrench_world = self.plant.wrench_world()
        wrench_tcp = np.concatenate([world_R_tcp.T @ wrench_world[:3], world_R_tcp.T @ wrench_world[3:]]) + self.extra_wrench_tcp
        sensor_T_tcp = invert(self.geometry.left.tcp_T_sensor(self.gripper_width_m))
        left = transform_wrench(sensor_T_tcp, wrench_tcp)
        return WrenchSamples(np.array([self.time_s]), left[None, :], np.zeros((1, 6)))

    def command_tcp_pose(self, world_T_tcp: np.ndarray) -> None:
        """Applied at the next tick, as a servo would."""
        self._pending_command = np.asarray(world_T_tcp, dtype=float).copy()

    def command_gripper_velocity(self, opening_speed_m_s: float) -> None:
        """Integrated every tick within the stroke."""
        self._gripper_speed_m_s = float(opening_speed_m_s)

    def hold(self) -> None:
        """Drop the pending motion command and stop the fingers."""
        self._pending_command = None
        self._gripper_speed_m_s = 0.0
        self.held = True

    def wait_for_tick(self) -> float:
        """Advance the simulated clock by one period, applying the last command."""
        if self._pending_command is not None:
            self.plant.apply_command(self._pending_command, self.control_period_s)
            self._pending_command = None
        self.gripper_width_m = float(np.clip(self.gripper_width_m + self._gripper_speed_m_s * self.control_period_s, 0.0, self.max_width_m))
        self.time_s += self.control_period_s
        return self.time_s
