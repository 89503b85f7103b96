"""What the two networks share when they are built (both residual heads start near zero)."""
from __future__ import annotations

import torch


def init_small(layer: torch.nn.Linear, std: float = 1e-4) -> None:
    """Start a residual output layer near zero, so the network starts at what its residual
    connection passes through; not exactly zero, so gradients reach the layers before it."""
    torch.nn.init.normal_(layer.weight, std=std)
    torch.nn.init.zeros_(layer.bias)
