"""PVCNN++ blocks of `model.pvcnn` in numpy, for one sample: shared MLPs, PVConv, set abstraction,
feature propagation. Channels-last (features [N, C], coords [N, 3]); batch norm folded at load time.

Where torch concatenates features along channels, these take the parts as a tuple instead ([N, C_i]
each, any memory layout): the first layer's product is split over them, and no wide copy is made.
"""
from __future__ import annotations

import numpy as np

from ..configs import ConvSpec, FPSpec, SASpec
from . import pointops
from .geometry import Geometry, VoxelGrid
from .layers import Weights, as32, fold, linear, sigmoid

# The largest voxel grid the engine runs: `lite` has 16^3; the authors' 32^3 grids (8x the voxels, 4x the
# channels) are what PyTorch is for.
MAX_RESOLUTION = 16


class SharedMLP:
    """Per-point (or per-neighbour) layers, each x @ W + b (its batch norm folded in), then ReLU."""

    def __init__(self, w: Weights, prefix: str, in_channels: int, channels, kernel_dims: int = 1):
        self.layers = []
        for i, out in enumerate(channels):
            self.layers.append(linear(w, f"{prefix}.{3 * i}", in_channels, out, batch_norm=f"{prefix}.{3 * i + 1}",
                                      kernel_dims=kernel_dims))
            in_channels = out
        self.out_channels = in_channels

    def __call__(self, x) -> np.ndarray:
        """x [..., C_in], or a tuple of parts [N, C_i] that make C_in together -> [..., C_out]."""
        parts = x if isinstance(x, tuple) else (x,)
        lead = parts[0].shape[:-1]
        (weight, bias), x, start = self.layers[0], None, 0
        for part in parts:                            # one matrix product per part, not per leading index
            c = part.shape[-1]
            y = part.reshape(-1, c) @ weight[start:start + c]
            x = y if x is None else np.add(x, y, out=x)
            start += c
        x += bias
        np.maximum(x, 0, out=x)
        return self.rest(x).reshape(*lead, -1)

    def rest(self, x: np.ndarray) -> np.ndarray:
        """The layers after the first, on its output [R, C_1]."""
        for weight, bias in self.layers[1:]:
            x = x @ weight
            x += bias
            np.maximum(x, 0, out=x)
        return x

    def grouped(self, coords: np.ndarray, features: np.ndarray, centers: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """The MLP on [neighbour - centre, neighbour features] [M, K, 3 + C] without building it: the first
        layer is linear, so every point is projected once and the projections are gathered, less the
        centre's (K times fewer products than on the grouped rows) -> [M, K, C_out]."""
        weight, bias = self.layers[0]
        points = coords @ weight[:3]
        points += features @ weight[3:]
        x = points[idx]
        x -= (centers @ weight[:3] - bias)[:, None]
        np.maximum(x, 0, out=x)
        m, k = idx.shape
        return self.rest(x.reshape(m * k, -1)).reshape(m, k, -1)


def _leaky_relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, np.float32(0.1) * x, out=x)


class PVConv:
    """Voxel branch (voxelise -> [conv 3x3x3, BN, LeakyReLU 0.1] x 2 -> SE -> devoxelise) plus a point MLP."""

    def __init__(self, w: Weights, prefix: str, in_channels: int, out_channels: int, resolution: int):
        self.resolution = resolution
        v = f"{prefix}.voxel_layers"
        convs = []
        for k, (conv, bn, c_in) in enumerate(((0, 1, in_channels), (3, 4, out_channels))):
            weight = w.take(f"{v}.{conv}.weight", (out_channels, c_in, 3, 3, 3))
            weight, bias = fold(weight, w.take(f"{v}.{conv}.bias", (out_channels,)), w, f"{v}.{bn}", 1e-4)
            convs.append((as32(pointops.conv_weight(weight, "scatter" if k == 0 else "dense")), bias))
        (self.w1, self.b1), (self.w2, self.b2) = convs
        squeeze = out_channels // 8
        self.se1 = as32(w.take(f"{v}.6.fc.0.weight", (squeeze, out_channels)).T)
        self.se2 = as32(w.take(f"{v}.6.fc.2.weight", (out_channels, squeeze)).T)
        self.point_mlp = SharedMLP(w, f"{prefix}.point_features", in_channels, [out_channels])

    def __call__(self, features, grid: VoxelGrid) -> np.ndarray:
        """features [N, C_in] (or a tuple of parts) of the points whose voxels `grid` gives -> [N, C_out]."""
        means = pointops.voxel_means(features if isinstance(features, tuple) else (features,), grid.layout)
        voxels = _leaky_relu(pointops.conv3d_sparse(grid.layout.cells, means, self.w1, self.b1, self.resolution))
        voxels = _leaky_relu(pointops.conv3d_dense(voxels, self.w2, self.b2))
        excite = sigmoid(np.maximum(voxels.mean(axis=(0, 1, 2)) @ self.se1, 0) @ self.se2)
        out = pointops.devoxelize(voxels, grid.corners)
        out *= excite                                 # SE scales channels, so after devoxelising too
        out += self.point_mlp(features)
        return out


def pvconv_stack(w: Weights, prefix: str, in_channels: int, spec: ConvSpec) -> tuple[list, int]:
    layers = []
    if spec:
        out_channels, n_conv, resolution = spec
        for k in range(n_conv):
            layers.append(PVConv(w, f"{prefix}.{k}", in_channels, out_channels, resolution))
            in_channels = out_channels
    return layers, in_channels


class SetAbstraction:
    """PVConv stack, furthest point sampling, ball query, a shared MLP on [neighbour - centre,
    neighbour features] max-pooled over the neighbours."""

    def __init__(self, w: Weights, prefix: str, in_channels: int, spec: SASpec):
        conv_spec, (self.num_centers, self.radius, self.num_neighbors, mlp) = spec
        self.convs, channels = pvconv_stack(w, f"{prefix}.convs", in_channels, conv_spec)
        self.mlp = SharedMLP(w, f"{prefix}.mlp", channels + 3, mlp, kernel_dims=2)
        self.out_channels = self.mlp.out_channels

    def __call__(self, features, coords: np.ndarray, geometry: Geometry, level: int) -> tuple[np.ndarray, np.ndarray]:
        """features [N, C] (or a tuple of parts) of the points coords [N, 3] of `level` -> (features
        [M, C_out], centres [M, 3])."""
        for conv in self.convs:
            features = conv(features, geometry.get("voxels", level, conv.resolution))
        if isinstance(features, tuple):
            features = np.concatenate(features, axis=1)
        centers, idx = geometry.get("group", level)                             # idx [M, K]
        return self.mlp.grouped(coords, features, centers, idx).max(axis=1), centers


class FeaturePropagation:
    """Three-NN interpolation to the finer points, [interpolated, skip] through a shared MLP, then PVConvs."""

    def __init__(self, w: Weights, prefix: str, in_channels: int, skip_channels: int, spec: FPSpec):
        mlp, conv_spec = spec
        self.mlp = SharedMLP(w, f"{prefix}.mlp", in_channels + skip_channels, mlp)
        self.convs, self.out_channels = pvconv_stack(w, f"{prefix}.convs", self.mlp.out_channels, conv_spec)

    def __call__(self, coarse_feats: np.ndarray, skip_feats: np.ndarray, geometry: Geometry, fine: int) -> np.ndarray:
        """coarse_feats [Nc, C] of level fine + 1, skip_feats [Nf, S] of level `fine` -> [Nf, C_out]."""
        up = pointops.interpolate(coarse_feats, geometry.get("nn", fine))
        features = self.mlp((up, skip_feats))
        for conv in self.convs:
            features = conv(features, geometry.get("voxels", fine, conv.resolution))
        return features
