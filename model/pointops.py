"""Point-voxel operators of PVCNN / PointNet++ in pure PyTorch (docs/method.md §5).

The reference code needs compiled CUDA kernels; these are gather / scatter_add versions with the
same semantics, so the same weights run on CPU, CUDA and Apple MPS. Nothing here uses float64
(MPS has none). Layout: point coordinates and features are channel-first, coords [B, 3, N] in
metres, features [B, C, N]; indices are int64. No gradient flows to coordinates (as in the
reference kernels); features get theirs through the gathers and scatters.
"""
from __future__ import annotations

import torch

# Only keeps a degenerate cloud (all points identical, radius 0) from dividing 0 by 0; it is far
# below the radius of any real cloud, so it changes nothing else.
_DEGENERATE_RADIUS = 1e-12


def normalize_coords(coords: torch.Tensor, resolution: int) -> torch.Tensor:
    """Voxel-grid coordinates of each point, per sample (PVCNN voxelisation, eps = 0).

    coords: [B, 3, N] metres. Returns u: [B, 3, N] floats in [0, R-1]: the cloud is centred on
    its centroid, scaled by 1 / (2 * max radius) and shifted by 0.5 into [0, 1]^3, then times R
    (not R-1) and clamped to [0, R-1]. Axis order stays (x, y, z).
    """
    c = coords.detach()
    # The centroid and radius in float64, each rounded once to float32: the same values from any summation
    # order, so the numpy engine (`model.engine.pointops`) puts every point in the same voxel (points
    # of flat surfaces share coordinates, and one rounding flips a whole floor into the next voxel).
    # MPS has no float64: there they are computed on the CPU.
    wide = c.double() if c.device.type != "mps" else c.cpu().double()
    mean = wide.mean(dim=2, keepdim=True).float().to(c.device)
    c = c - mean
    wide = c.double() if c.device.type != "mps" else c.cpu().double()
    radius = wide.square().sum(dim=1).amax(dim=1).sqrt().float().to(c.device).view(-1, 1, 1)   # [B, 1, 1]
    c = c / (2.0 * radius).clamp_min(_DEGENERATE_RADIUS) + 0.5
    return (c * resolution).clamp_(0.0, resolution - 1)


def _flat_voxel_index(v: torch.Tensor, resolution: int) -> torch.Tensor:
    """v: [B, 3, ...] integer voxel coordinates (x, y, z) -> [B, ...] flat index x*R^2 + y*R + z."""
    return (v[:, 0] * resolution + v[:, 1]) * resolution + v[:, 2]


def avg_voxelize(features: torch.Tensor, u: torch.Tensor, resolution: int) -> torch.Tensor:
    """Average the features of the points that fall in each voxel.

    features: [B, C, N]; u: [B, 3, N] from `normalize_coords`. Returns [B, C, R, R, R] with axes
    (x, y, z); a point goes to voxel round(u) (round half to even, as torch.round); empty voxels
    are 0. The gradient reaching a point is its voxel's gradient divided by the voxel's count.
    """
    b, c, n = features.shape
    r3 = resolution ** 3
    flat = _flat_voxel_index(torch.round(u).long(), resolution)     # [B, N]
    sums = features.new_zeros(b, c, r3).scatter_add_(2, flat[:, None, :].expand(b, c, n), features)
    counts = features.new_zeros(b, 1, r3).scatter_add_(2, flat[:, None, :],
                                                       features.new_ones(b, 1, n))
    return (sums / counts.clamp_min(1.0)).view(b, c, resolution, resolution, resolution)


def trilinear_devoxelize(grid: torch.Tensor, u: torch.Tensor, resolution: int) -> torch.Tensor:
    """Trilinear interpolation of a voxel grid at the points, voxel i sitting at coordinate i.

    grid: [B, C, R, R, R] axes (x, y, z); u: [B, 3, N] in [0, R-1]. Returns [B, C, N].
    An 8-corner gather: it runs everywhere, while grid_sample 3-D is missing on MPS in many
    torch releases. The reference takes the upper corner lo+1 only where the fraction f > 0;
    min(lo+1, R-1) gives the same value, because the upper corner's weight f is 0 exactly there.
    """
    b, c = grid.shape[:2]
    n = u.shape[2]
    u = u.detach()
    lo = u.floor()
    frac = u - lo                                                   # [B, 3, N]
    lo = lo.long()
    hi = (lo + 1).clamp_max(resolution - 1)
    # per axis: (lower, upper) corner index and weight, [B, 2, N]; the 8 corners are their products
    ix, iy, iz = (torch.stack([lo[:, a], hi[:, a]], dim=1) for a in range(3))
    wx, wy, wz = (torch.stack([1 - frac[:, a], frac[:, a]], dim=1) for a in range(3))
    index = ((ix[:, :, None, None] * resolution + iy[:, None, :, None]) * resolution
             + iz[:, None, None, :])                                # [B, 2, 2, 2, N]
    weight = wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]
    index = index.reshape(b, 1, 8 * n).expand(b, c, 8 * n)          # one gather for all corners
    values = grid.reshape(b, c, -1).gather(2, index).view(b, c, 8, n)
    return (values * weight.view(b, 1, 8, n)).sum(dim=2)


@torch.no_grad()
def furthest_point_sample(coords: torch.Tensor, num_centers: int) -> torch.Tensor:
    """Furthest point sampling: indices of `num_centers` well-spread points.

    coords: [B, 3, N] (channel-first, like every op here). Returns [B, M] int64. The first centre
    is point 0; each next one maximises the squared distance to the centres chosen so far, ties
    going to the lowest index (torch.argmax returns the first maximum). Sequential: M steps over
    [B, N] tensors, ~0.025 ms per centre on 2 CPU threads at N = 5000.
    """
    b, _, n = coords.shape
    coords = coords.detach().contiguous()
    dist = coords.new_full((b, n), 1e38)
    diff = torch.empty_like(coords)
    d2 = coords.new_empty(b, n)
    idx = torch.zeros(b, 1, 1, dtype=torch.long, device=coords.device)
    picked = [idx]
    for _ in range(num_centers - 1):
        # out= buffers: the loop is launch-bound, so fewer allocations are measurably faster
        last = torch.gather(coords, 2, idx.expand(b, 3, 1))
        torch.sub(coords, last, out=diff)
        diff.square_()
        torch.sum(diff, dim=1, out=d2)
        torch.minimum(dist, d2, out=dist)
        idx = dist.argmax(dim=1, keepdim=True).unsqueeze(1)
        picked.append(idx)
    return torch.cat(picked, dim=1).view(b, num_centers)


def gather_points(coords: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """coords (or features): [B, C, N]; idx: [B, M] -> [B, C, M]."""
    b, c, _ = coords.shape
    return coords.gather(2, idx[:, None, :].expand(b, c, idx.shape[1]))


def _squared_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a: [B, 3, M], b: [B, 3, N] -> [B, M, N] squared distances, by coordinate differences
    (not the |a|^2 - 2ab + |b|^2 expansion, whose cancellation would move radius decisions)."""
    a = a.detach()
    b = b.detach()
    d = (a[:, 0, :, None] - b[:, 0, None, :]).square_()
    d += (a[:, 1, :, None] - b[:, 1, None, :]).square_()
    d += (a[:, 2, :, None] - b[:, 2, None, :]).square_()
    return d


@torch.no_grad()
def ball_query(centers: torch.Tensor, coords: torch.Tensor, radius: float,
               num_neighbors: int) -> torch.Tensor:
    """Neighbours of each centre within a ball (PointNet++ ball query).

    centers: [B, 3, M]; coords: [B, 3, N]; radius in metres. Returns idx [B, M, K] int64: the
    first K points in index order with |p - c|^2 < r^2 (strict), not the K nearest. Slots past
    the last found are filled with the first found index (0 if none was found).
    """
    n = coords.shape[2]
    inside = _squared_distances(centers, coords) < radius * radius  # [B, M, N]
    arange = torch.arange(n, device=coords.device)
    key = torch.where(inside, arange, n)                            # n marks "not inside"
    k = min(num_neighbors, n)
    idx = key.topk(k, dim=2, largest=False, sorted=True).values     # first k inside, in order
    if k < num_neighbors:
        idx = torch.cat([idx, idx.new_full((*idx.shape[:2], num_neighbors - k), n)], dim=2)
    first = idx[:, :, :1]
    first = torch.where(first == n, 0, first)
    return torch.where(idx == n, first, idx)


def group(features: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Gather neighbour features: features [B, C, N], idx [B, M, K] -> [B, C, M, K]."""
    b, c, _ = features.shape
    m, k = idx.shape[1:]
    flat = idx.reshape(b, 1, m * k).expand(b, c, m * k)
    return features.gather(2, flat).view(b, c, m, k)


def group_relative_coords(coords: torch.Tensor, centers: torch.Tensor,
                          idx: torch.Tensor) -> torch.Tensor:
    """Neighbour positions relative to their centre, in metres (not divided by the radius).

    coords: [B, 3, N]; centers: [B, 3, M]; idx: [B, M, K]. Returns [B, 3, M, K].
    """
    return group(coords.detach(), idx) - centers.detach()[:, :, :, None]


def three_nn_interpolate(fine_coords: torch.Tensor, coarse_coords: torch.Tensor,
                         coarse_feats: torch.Tensor) -> torch.Tensor:
    """Inverse squared-distance interpolation from the 3 nearest coarse points (PointNet++ FP).

    fine_coords: [B, 3, Nf]; coarse_coords: [B, 3, Nc]; coarse_feats: [B, C, Nc].
    Returns [B, C, Nf]: sum_i w_i f_i with w_i = (1/d_i) / sum_k (1/d_k), d_i the squared distance
    clamped to [1e-10, 1e10]. With fewer than 3 coarse points, all of them are used.
    """
    b, c, nc = coarse_feats.shape
    nf = fine_coords.shape[2]
    k = min(3, nc)
    d2, idx = _squared_distances(fine_coords, coarse_coords).topk(k, dim=2, largest=False)
    inv = 1.0 / d2.clamp_(1e-10, 1e10)                              # [B, Nf, k]
    w = inv / inv.sum(dim=2, keepdim=True)
    near = coarse_feats.gather(2, idx.reshape(b, 1, nf * k).expand(b, c, nf * k))
    return (near.view(b, c, nf, k) * w[:, None]).sum(dim=3)
