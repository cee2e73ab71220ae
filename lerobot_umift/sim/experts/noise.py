"""Execution noise for scripted demonstrations: a slow random offset on the commanded positions and yaw.

A scripted expert drives one path per scene; a learnt policy that is a few millimetres off that path
meets states no demonstration showed (a grasp off the eraser's centre, a press started beside the
lane), and its errors compound. Noise injected into the *executed* command while the demonstration
is recorded (DART, Laskey et al. 2017) makes the demonstrations visit such states. Here the offset is
an Ornstein-Uhlenbeck process: it drifts over ``tau_s`` and decays back, so from a displaced state
the recorded future poses lead back towards the expert's path, and the labels derived from them
(SPEC 5 labels come from the measured poses and forces, not from the expert's commands) show that
recovery. The same offset moves the reference and the virtual target, so the commanded spring
force k x (virtual - reference) is the expert's; stiffness, width and grasp force are untouched.

A second, independent process of the same kind turns both commanded orientations about the world
vertical (yaw), about the TCP: an expert that reads the object's yaw from privileged state grasps it
exactly square, where a policy that reads it from the images is a few degrees off and meets finger
forces no square grasp shows (a pad pressing on a corner of the holder, a twisting couple across the
fingers). Its generator is apart from the positions', so adding yaw noise leaves the position offsets
of a recording as they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_umift.features import ACP_ACTION_SLICES
from lerobot_umift.geometry.poses import rotation_from_rows
from lerobot_umift.geometry.se3 import rot_z

_REFERENCE_POSITION = slice(ACP_ACTION_SLICES["reference_pose9"].start, ACP_ACTION_SLICES["reference_pose9"].start + 3)
_VIRTUAL_POSITION = slice(ACP_ACTION_SLICES["virtual_pose9"].start, ACP_ACTION_SLICES["virtual_pose9"].start + 3)
_REFERENCE_ROWS = slice(_REFERENCE_POSITION.stop, ACP_ACTION_SLICES["reference_pose9"].stop)
_VIRTUAL_ROWS = slice(_VIRTUAL_POSITION.stop, ACP_ACTION_SLICES["virtual_pose9"].stop)
MAX_YAW_SIGMA_DEG = 30.0


@dataclass(frozen=True)
class ExecutionNoiseConfig:
    """The offset process.

    Args:
        sigma_m: stationary standard deviation of the offset along each world axis (0: no noise).
        tau_s: correlation time: the offset decays by ``1/e`` in this time when no new noise enters
            (both processes).
        sigma_yaw_rad: stationary standard deviation of the yaw offset about the world vertical (0: none).
    """

    sigma_m: float = 0.0
    tau_s: float = 0.5
    sigma_yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma_m) and 0.0 <= self.sigma_m <= 0.05):
            raise ValueError(f"execution noise sigma must be in [0, 50] mm, got {1000 * self.sigma_m:g} mm: set --execution-noise-mm")
        if not (math.isfinite(self.tau_s) and self.tau_s > 0.0):
            raise ValueError(f"execution noise correlation time must be > 0 s, got {self.tau_s:g}: set --execution-noise-tau-s")
        if not (math.isfinite(self.sigma_yaw_rad) and 0.0 <= math.degrees(self.sigma_yaw_rad) <= MAX_YAW_SIGMA_DEG):
            raise ValueError(f"execution yaw noise sigma must be in [0, {MAX_YAW_SIGMA_DEG:g}] deg, got "
                             f"{math.degrees(self.sigma_yaw_rad):g} deg: set --execution-noise-deg")

    @property
    def enabled(self) -> bool:
        """Whether any noise is added."""
        return self.sigma_m > 0.0 or self.sigma_yaw_rad > 0.0

    def describe(self) -> str:
        """``"3 mm and 5 deg of execution noise (tau 0.5 s)"``, or ``"no execution noise"``."""
        parts = []
        if self.sigma_m > 0.0:
            parts.append(f"{1000 * self.sigma_m:g} mm")
        if self.sigma_yaw_rad > 0.0:
            parts.append(f"{math.degrees(self.sigma_yaw_rad):g} deg")
        return f"{' and '.join(parts)} of execution noise (tau {self.tau_s:g} s)" if parts else "no execution noise"


def ou_step(offset: np.ndarray, dt_s: float, sigma: float, tau_s: float, rng: np.random.Generator) -> np.ndarray:
    """One exact Ornstein-Uhlenbeck step of ``dt_s``: decays ``offset`` over ``tau_s`` and adds the noise that keeps
    its stationary std at ``sigma``."""
    decay = math.exp(-dt_s / tau_s)
    return decay * offset + sigma * math.sqrt(1.0 - decay * decay) * rng.standard_normal(offset.shape)


def yawed_rows(rows6: np.ndarray, yaw_rad: float) -> np.ndarray:
    """pose9 rotation rows (6,) of the orientation turned by ``yaw_rad`` about the world vertical."""
    return (rot_z(yaw_rad) @ rotation_from_rows(rows6))[:2].reshape(6)


def _offset_generator(seed: int | None, stream: int = 1) -> np.random.Generator:
    """The offsets' generator for ``seed`` (stream 1: positions, 2: yaw): apart from the expert's, which the same seed
    seeds, and from each other."""
    return np.random.default_rng(None if seed is None else [seed, stream])


class NoisyExpert:
    """An expert whose commanded reference and virtual-target positions carry one shared offset process, and their
    orientations one shared yaw process.

    Same interface as the experts (:meth:`reset` after ``env.reset``, then :meth:`act` each step).
    The offset starts at zero each episode (the robot starts where it is) and is drawn from the
    wrapper's own generator, seeded apart from the expert's (which uses the same seed). As with the
    experts, ``reset(env, seed=s)`` draws the episode's offsets from ``s`` alone, so an episode is
    the same whatever was recorded before it.
    """

    def __init__(self, expert, config: ExecutionNoiseConfig, seed: int | None = None) -> None:
        self.expert = expert
        self.config = config
        self.rng = _offset_generator(seed)
        self.yaw_rng = _offset_generator(seed, stream=2)
        self.offset_m = np.zeros(3)
        self.yaw_rad = np.zeros(1)
        self.dt_s = 0.1

    def reset(self, env, seed: int | None = None) -> None:
        """Reset the expert and the offset; with ``seed``, this episode's draws are that seed's alone."""
        self.expert.reset(env, seed=seed)
        if seed is not None:
            self.rng = _offset_generator(seed)
            self.yaw_rng = _offset_generator(seed, stream=2)
        self.offset_m = np.zeros(3)
        self.yaw_rad = np.zeros(1)
        self.dt_s = 1.0 / float(env.unwrapped.fps)

    def act(self, observation=None) -> np.ndarray:
        """The expert's action with the offset of this step added to both positions and its yaw to both orientations."""
        c = self.config
        action = np.array(self.expert.act(observation), dtype=np.float64, copy=True)
        self.offset_m = ou_step(self.offset_m, self.dt_s, c.sigma_m, c.tau_s, self.rng)
        action[_REFERENCE_POSITION] += self.offset_m
        action[_VIRTUAL_POSITION] += self.offset_m
        if c.sigma_yaw_rad > 0.0:
            self.yaw_rad = ou_step(self.yaw_rad, self.dt_s, c.sigma_yaw_rad, c.tau_s, self.yaw_rng)
            for rows in (_REFERENCE_ROWS, _VIRTUAL_ROWS):
                action[rows] = yawed_rows(action[rows], float(self.yaw_rad[0]))
        return action
