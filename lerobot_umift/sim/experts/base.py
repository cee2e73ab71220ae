"""What every scripted expert shares: its config, its random draws, and how an episode's seed sets them."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np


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
