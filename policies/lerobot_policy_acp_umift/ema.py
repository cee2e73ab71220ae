"""Exponential moving average of a model's weights (SPEC 6: the public ACP training uses EMA).

The averaged copy is what the policy acts with and what a checkpoint stores; the trained copy is
what the optimiser moves. The decay warms up as diffusion-policy codebases do,
``1 - (1 + step / inv_gamma) ** -power`` clipped to ``[min_decay, max_decay]``, so early averages
follow the fast-changing weights and late ones smooth over thousands of steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class EmaSchedule:
    """Warm-up schedule of the EMA decay.

    Args:
        power: warm-up exponent (0.75: decay 0.97 after 100 steps, 0.994 after 1k, 0.999 after 10k).
        inv_gamma: warm-up step scale.
        min_decay, max_decay: bounds of the decay.
    """

    power: float = 0.75
    inv_gamma: float = 1.0
    min_decay: float = 0.0
    max_decay: float = 0.9999

    def __post_init__(self) -> None:
        if self.power <= 0 or self.inv_gamma <= 0:
            raise ValueError(f"EMA power and inv_gamma must be positive, got {self.power} and {self.inv_gamma}")
        if not 0.0 <= self.min_decay <= self.max_decay < 1.0:
            raise ValueError(f"EMA decay bounds must satisfy 0 <= min <= max < 1, got {self.min_decay}, {self.max_decay}")

    def decay(self, step: int) -> float:
        """Decay applied at optimiser step ``step`` (1 for the first update); 0 before any step."""
        if step <= 0:
            return 0.0
        value = 1.0 - (1.0 + step / self.inv_gamma) ** -self.power
        return min(max(value, self.min_decay), self.max_decay)


@torch.no_grad()
def update_average(average: nn.Module, model: nn.Module, decay: float) -> None:
    """``average <- decay * average + (1 - decay) * model`` for floating parameters; buffers are copied."""
    for (name, avg), (other_name, param) in zip(average.named_parameters(), model.named_parameters(), strict=True):
        if name != other_name:
            raise ValueError(f"EMA copy and model disagree on parameter order: {name} vs {other_name}")
        avg.lerp_(param.detach().to(avg.dtype), 1.0 - decay)
    for avg_buffer, buffer in zip(average.buffers(), model.buffers(), strict=True):
        avg_buffer.copy_(buffer)
