"""What every scripted expert shares: its config, its random draws, and how an episode's seed sets them."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, ClassVar

import numpy as np


def check_ranges(config: Any, names: Iterable[str], floor: float = 0.0) -> None:
    """Raise ValueError unless each named ``(low, high)`` field of ``config`` has ``floor <= low <= high``."""
    for name in names:
        low, high = getattr(config, name)
        if not (floor <= low <= high):
            raise ValueError(f"{type(config).__name__}.{name} must be (low, high) with {floor:g} <= low <= high, got {(low, high)}")


def check_non_negative(config: Any, names: Iterable[str]) -> None:
    """Raise ValueError unless each named field of ``config`` is >= 0."""
    for name in names:
        if not getattr(config, name) >= 0:
            raise ValueError(f"{type(config).__name__}.{name} must be >= 0, got {getattr(config, name)}")


def check_positive(config: Any, names: Iterable[str]) -> None:
    """Raise ValueError unless each named field of ``config`` is > 0."""
    for name in names:
        if not getattr(config, name) > 0:
            raise ValueError(f"{type(config).__name__}.{name} must be positive, got {getattr(config, name)}")


class ScriptedExpert:
    """Base of the task experts: call :meth:`reset` after ``env.reset``, then ``act`` once per step.

    Each episode's random draws (forces, stiffness, speed, aim errors) are made in ``reset``.
    ``reset(env, seed=s)``, as the recorders call it with the env's seed, draws them from a
    generator seeded with ``s`` alone: an episode is the same whatever was recorded before it,
    so ``umift sim-record --seed s --episodes 1`` gives again the episode that seed gave in a
    longer recording. Without a seed, the draws go on from the generator made at construction.
    """

    config_class: ClassVar[type]  # what ``umift sim-record --expert-setting`` sets

    def __init__(self, config: Any | None = None, seed: int | None = None) -> None:
        self.config = config or self.config_class()
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int | None) -> None:
        """Start this episode's draws from ``seed`` (no change when it is None)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def start_episode(self, env: Any, seed: int | None, first_phase: str) -> dict[str, Any]:
        """The start every expert's ``reset`` shares: reseed, bind the unwrapped env, put the
        reference at the robot's TCP pose and enter ``first_phase``; returns the privileged state."""
        self.reseed(seed)
        self.env = env.unwrapped
        state = self.env.privileged_state()
        self.dt_s = 1.0 / self.env.fps
        self.reference = state["world_T_tcp"].copy()
        self.next_phase(first_phase)
        return state

    def next_phase(self, phase: str) -> None:
        """Enter ``phase``, counting its steps from 0."""
        self.phase = phase
        self.phase_steps = 0
