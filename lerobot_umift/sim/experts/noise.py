"""Execution noise for scripted demonstrations: a slow random offset on the commanded positions.

A scripted expert drives one path per scene; a learnt policy that is a few millimetres off that path
meets states no demonstration showed (a grasp off the eraser's centre, a press started beside the
lane), and its errors compound. Noise injected into the *executed* command while the demonstration
is recorded (DART, Laskey et al. 2017) makes the demonstrations visit such states. Here the offset is
an Ornstein-Uhlenbeck process: it drifts over ``tau_s`` and decays back, so from a displaced state
the recorded future poses lead back towards the expert's path, and the labels derived from them
(SPEC 5 labels come from the measured poses and forces, not from the expert's commands) show that
recovery. The same offset moves the reference and the virtual target, so the commanded spring
force k x (virtual - reference) is the expert's; rotations, stiffness, width and grasp force are
untouched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_umift.features import ACP_ACTION_SLICES

_REFERENCE_POSITION = slice(ACP_ACTION_SLICES["reference_pose9"].start, ACP_ACTION_SLICES["reference_pose9"].start + 3)
_VIRTUAL_POSITION = slice(ACP_ACTION_SLICES["virtual_pose9"].start, ACP_ACTION_SLICES["virtual_pose9"].start + 3)


@dataclass(frozen=True)
class ExecutionNoiseConfig:
    """The offset process.

    Args:
        sigma_m: stationary standard deviation of the offset along each world axis (0: no noise).
        tau_s: correlation time: the offset decays by ``1/e`` in this time when no new noise enters.
    """

    sigma_m: float = 0.0
    tau_s: float = 0.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma_m) and 0.0 <= self.sigma_m <= 0.05):
            raise ValueError(f"execution noise sigma must be in [0, 50] mm, got {1000 * self.sigma_m:g} mm: set --execution-noise-mm")
        if not (math.isfinite(self.tau_s) and self.tau_s > 0.0):
            raise ValueError(f"execution noise correlation time must be > 0 s, got {self.tau_s:g}: set --execution-noise-tau-s")

    @property
    def enabled(self) -> bool:
        """Whether any noise is added."""
        return self.sigma_m > 0.0


def ou_step(offset: np.ndarray, dt_s: float, config: ExecutionNoiseConfig, rng: np.random.Generator) -> np.ndarray:
    """One exact Ornstein-Uhlenbeck step of ``dt_s``: decays ``offset`` and adds the noise that keeps its std at ``sigma_m``."""
    decay = math.exp(-dt_s / config.tau_s)
    return decay * offset + config.sigma_m * math.sqrt(1.0 - decay * decay) * rng.standard_normal(offset.shape)


def _offset_generator(seed: int | None) -> np.random.Generator:
    """The offsets' generator for ``seed``: apart from the expert's, which the same seed seeds."""
    return np.random.default_rng(None if seed is None else [seed, 1])


class NoisyExpert:
    """An expert whose commanded reference and virtual-target positions carry one shared offset process.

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
        self.offset_m = np.zeros(3)
        self.dt_s = 0.1

    def reset(self, env, seed: int | None = None) -> None:
        """Reset the expert and the offset; with ``seed``, this episode's draws are that seed's alone."""
        self.expert.reset(env, seed=seed)
        if seed is not None:
            self.rng = _offset_generator(seed)
        self.offset_m = np.zeros(3)
        self.dt_s = 1.0 / float(env.unwrapped.fps)

    def act(self, observation=None) -> np.ndarray:
        """The expert's action with the offset of this step added to both positions."""
        action = np.array(self.expert.act(observation), dtype=np.float64, copy=True)
        self.offset_m = ou_step(self.offset_m, self.dt_s, self.config, self.rng)
        action[_REFERENCE_POSITION] += self.offset_m
        action[_VIRTUAL_POSITION] += self.offset_m
        return action
