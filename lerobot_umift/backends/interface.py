"""The small interface every arm backend implements, simulated (MuJoCo) or real (UR5e + WSG50 + CoinFT).

The compliance loop (:mod:`lerobot_umift.control.loop`) is written against this and nothing
else, so the same controller code runs in simulation and on hardware. Frames and units:
``world`` is the robot base frame; wrenches are the EXTERNAL wrench on each finger's sensor, in
that sensor's frame (``lerobot_umift.control.fingers`` says where the sensors sit), tared;
widths in metres; times in seconds on the backend's clock (sim time or ``time.monotonic``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class RobotState:
    """One synchronised reading of the arm and gripper."""

    time_s: float
    world_T_tcp: np.ndarray
    joint_positions_rad: np.ndarray
    gripper_width_m: float


@dataclass(frozen=True)
class WrenchSamples:
    """Finger wrench samples (sensor frames), oldest first; possibly none."""

    time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    left: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    right: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    def __post_init__(self) -> None:
        n = len(self.time_s)
        if np.shape(self.left) != (n, 6) or np.shape(self.right) != (n, 6):
            raise ValueError(
                f"WrenchSamples needs (N, 6) left/right arrays matching N={n} timestamps, "
                f"got {np.shape(self.left)} and {np.shape(self.right)}"
            )

    def __len__(self) -> int:
        return len(self.time_s)


@runtime_checkable
class RobotBackend(Protocol):
    """What the compliance loop needs from an arm. Methods never block longer than one tick.

    A backend whose :meth:`wait_for_tick` only sleeps (it changes no state a reader could see half-done)
    may say so with a class attribute ``waits_by_sleeping = True``; the control runner then waits
    outside the lock that readers of the backend's state take.
    """

    control_period_s: float

    def connect(self) -> None:
        """Open connections / build the model; idempotent."""

    def disconnect(self) -> None:
        """Stop motion safely and release resources; idempotent."""

    def read_state(self) -> RobotState:
        """The latest TCP pose, joints and gripper width."""

    def read_new_wrenches(self) -> WrenchSamples:
        """All finger wrench samples that arrived since the previous call."""

    def command_tcp_pose(self, world_T_tcp: np.ndarray) -> None:
        """Servo target for the next tick (servoL on the UR5e)."""

    def command_gripper_velocity(self, opening_speed_m_s: float) -> None:
        """Finger opening speed (positive opens, negative closes)."""

    def hold(self) -> None:
        """Stop the arm where it is and keep the gripper's grasp (safety stop)."""

    def wait_for_tick(self) -> float:
        """Advance to the next control tick and return its time: the simulator steps its physics by
        ``control_period_s``; the real backend sleeps on its rate limiter."""
