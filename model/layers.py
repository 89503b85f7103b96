"""What the two networks share: residual heads that start near zero, and the facing frame (each window
turned about +z so that its last observed hips line up with +x)."""
from __future__ import annotations

import torch


def init_small(layer: torch.nn.Linear, std: float = 1e-4) -> None:
    """Start a residual output layer near zero, so the network starts at what its residual
    connection passes through; not exactly zero, so gradients reach the layers before it."""
    torch.nn.init.normal_(layer.weight, std=std)
    torch.nn.init.zeros_(layer.bias)


def facing_turn(pose: torch.Tensor, hips) -> torch.Tensor:
    """[B, 3, 3] rotations about +z that turn each window's last observed left-minus-right hip
    vector onto +x. pose: [B, P, J*3] (any layout where hip differences are positions)."""
    last = pose[:, -1].reshape(pose.shape[0], -1, 3)
    across = last[:, hips[0], :2] - last[:, hips[1], :2]
    yaw = torch.atan2(across[:, 1], across[:, 0])
    c, s, zero, one = torch.cos(yaw), torch.sin(yaw), torch.zeros_like(yaw), torch.ones_like(yaw)
    return torch.stack([torch.stack([c, s, zero], -1), torch.stack([-s, c, zero], -1),
                        torch.stack([zero, zero, one], -1)], 1)


def turn_points(x: torch.Tensor, turn: torch.Tensor) -> torch.Tensor:
    """Apply [B, 3, 3] rotations to [B, ..., 3k] coordinates (k points per row, xyz each)."""
    shape = x.shape
    pts = x.reshape(shape[0], -1, 3)
    return (pts @ turn.transpose(1, 2)).reshape(shape)
