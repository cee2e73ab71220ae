"""The CoinFT calibration network as a torch module (SPEC 2), for training and export."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import torch
from torch import nn


class CoinFTMLP(nn.Module):
    """The SPEC 2 calibration MLP on normalised inputs: Linear+ReLU hidden layers, linear output.

    ``layer_sizes`` runs from the 12 inputs to the 6 outputs; SPEC 2's is ``calibration.LAYER_SIZES``.
    """

    def __init__(self, layer_sizes: Sequence[int]) -> None:
        super().__init__()
        sizes = tuple(int(s) for s in layer_sizes)
        if len(sizes) < 2 or any(s <= 0 for s in sizes):
            raise ValueError(f"layer_sizes must be at least two positive sizes, got {layer_sizes}")
        self.layer_sizes = sizes
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(sizes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Map normalised counts (N, 12) to normalised wrenches (N, 6)."""
        for layer in self.layers[:-1]:
            x = torch.relu(layer(x))
        return self.layers[-1](x)
