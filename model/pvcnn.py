"""PVCNN++ building blocks: shared MLPs, PVConv, set abstraction, feature propagation.

The modules of mit-han-lab/pvcnn, written anew on the pure-torch operators of `model.pointops`
(docs/method.md §5). Points are channel-first: features [B, C, N], coords [B, 3, N] in metres.

Block specs are plain tuples, as in the authors' yml (`model.configs`, docs/method.md §5).
"""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from . import pointops
from .configs import ConvSpec, FPSpec, SASpec


class SharedMLP(nn.Sequential):
    """Per-point (or per-neighbour) MLP: for each width, Conv 1x1 -> BN -> ReLU.

    dim=1: Conv1d/BN1d on [B, C, N]; dim=2: Conv2d/BN2d on grouped [B, C, M, K]. Every layer has
    BN and ReLU, the last one too (no plain linear output layer, as in PVCNN).
    """

    def __init__(self, in_channels: int, channels: Sequence[int], dim: int = 1):
        conv, bn = {1: (nn.Conv1d, nn.BatchNorm1d), 2: (nn.Conv2d, nn.BatchNorm2d)}[dim]
        layers: list[nn.Module] = []
        for out in channels:
            layers += [conv(in_channels, out, 1), bn(out), nn.ReLU(inplace=True)]
            in_channels = out
        super().__init__(*layers)
        self.out_channels = in_channels


class SE3d(nn.Module):
    """Squeeze-and-excitation on a voxel grid: [B, C, R, R, R] -> same shape, channels rescaled.

    The squeeze is the mean over all R^3 voxels, empty ones included.
    """

    def __init__(self, channels: int, reduction: int = 8):
        super().__init__()
        self.fc = nn.Sequential(
            nn.Linear(channels, channels // reduction, bias=False), nn.ReLU(inplace=True),
            nn.Linear(channels // reduction, channels, bias=False), nn.Sigmoid())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.fc(x.mean(dim=(2, 3, 4)))[:, :, None, None, None]


class PVConv(nn.Module):
    """Point-voxel convolution: a coarse voxel branch for context plus a per-point branch.

    Voxel branch: avg-voxelise (per-sample sphere normalisation) -> [Conv3d 3x3x3 -> BN3d(eps
    1e-4) -> LeakyReLU(0.1)] x 2 -> SE -> trilinear devoxelise. Point branch: SharedMLP. Summed.
    """

    def __init__(self, in_channels: int, out_channels: int, resolution: int, kernel_size: int = 3):
        super().__init__()
        self.resolution = resolution
        pad = kernel_size // 2
        self.voxel_layers = nn.Sequential(
            nn.Conv3d(in_channels, out_channels, kernel_size, padding=pad),
            nn.BatchNorm3d(out_channels, eps=1e-4), nn.LeakyReLU(0.1, inplace=True),
            nn.Conv3d(out_channels, out_channels, kernel_size, padding=pad),
            nn.BatchNorm3d(out_channels, eps=1e-4), nn.LeakyReLU(0.1, inplace=True),
            SE3d(out_channels))
        self.point_features = SharedMLP(in_channels, [out_channels])

    def forward(self, features: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
        """features [B, C_in, N], coords [B, 3, N] -> features [B, C_out, N]."""
        r = self.resolution
        u = pointops.normalize_coords(coords, r)
        grid = self.voxel_layers(pointops.avg_voxelize(features, u, r))
        return pointops.trilinear_devoxelize(grid, u, r) + self.point_features(features)


def _pvconv_stack(in_channels: int, spec: ConvSpec) -> tuple[nn.ModuleList, int]:
    """The PVConv blocks of a conv spec, and the channel count they end with."""
    layers = nn.ModuleList()
    if spec:
        out_channels, n_conv, resolution = spec
        for _ in range(n_conv):
            layers.append(PVConv(in_channels, out_channels, resolution))
            in_channels = out_channels
    return layers, in_channels


class SetAbstraction(nn.Module):
    """PVConv stack, then PointNet++ set abstraction to fewer points.

    FPS picks M centres; each gathers up to K neighbours in a ball of `radius` metres; a shared
    MLP on [neighbour - centre (3), neighbour features (C)] is max-pooled over the neighbours.
    """

    def __init__(self, in_channels: int, spec: SASpec):
        super().__init__()
        conv_spec, (self.num_centers, self.radius, self.num_neighbors, mlp) = spec
        self.convs, channels = _pvconv_stack(in_channels, conv_spec)
        self.mlp = SharedMLP(channels + 3, mlp, dim=2)
        self.out_channels = self.mlp.out_channels

    def forward(self, features: torch.Tensor,
                coords: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """features [B, C, N], coords [B, 3, N] -> (features [B, C_out, M], centres [B, 3, M])."""
        for conv in self.convs:
            features = conv(features, coords)
        centers = pointops.gather_points(
            coords, pointops.furthest_point_sample(coords, self.num_centers))
        idx = pointops.ball_query(centers, coords, self.radius, self.num_neighbors)
        grouped = torch.cat([pointops.group_relative_coords(coords, centers, idx),
                             pointops.group(features, idx)], dim=1)     # [B, 3 + C, M, K]
        return self.mlp(grouped).amax(dim=3), centers


class FeaturePropagation(nn.Module):
    """PointNet++ feature propagation back to finer points, then a PVConv stack.

    Coarse features are 3-NN interpolated to the fine points, concatenated [interpolated, skip],
    passed through a shared MLP, then through the PVConv blocks on the fine points.
    """

    def __init__(self, in_channels: int, skip_channels: int, spec: FPSpec):
        super().__init__()
        mlp, conv_spec = spec
        self.mlp = SharedMLP(in_channels + skip_channels, mlp, dim=1)
        self.convs, self.out_channels = _pvconv_stack(self.mlp.out_channels, conv_spec)

    def forward(self, coarse_feats: torch.Tensor, coarse_coords: torch.Tensor,
                skip_feats: torch.Tensor, fine_coords: torch.Tensor) -> torch.Tensor:
        """coarse_feats [B, C, Nc], coarse_coords [B, 3, Nc], skip_feats [B, S, Nf],
        fine_coords [B, 3, Nf] -> features [B, C_out, Nf]."""
        up = pointops.three_nn_interpolate(fine_coords, coarse_coords, coarse_feats)
        features = self.mlp(torch.cat([up, skip_feats], dim=1))
        for conv in self.convs:
            features = conv(features, fine_coords)
        return features
