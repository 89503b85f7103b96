"""The point-voxel operators of `model.pointops`, in numpy, for one sample (docs/method.md §5).

Channels-last, unlike the torch operators: coords [N, 3] metres, features [N, C], voxel grids
[R, R, R, C] with axes (x, y, z); indices int64; float32 throughout. Where the torch operator makes a
discrete choice (furthest point sampling, ball query, the voxel a point falls in) the same float32
operations run in the same order, so the choices are the same.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import as_strided

_DEGENERATE_RADIUS = np.float32(1e-12)       # as model.pointops: only keeps 0 / 0 away
CHUNK = 2 ** 22                               # distance-table entries at a time (16 MB of float32)


def normalize_coords(coords: np.ndarray, resolution: int) -> np.ndarray:
    """coords [N, 3] -> voxel-grid coordinates u [N, 3] in [0, R-1] (`model.pointops.normalize_coords`)."""
    # centroid and radius in float64, rounded once, as the torch operator: the same voxel for every point
    c = coords - coords.mean(axis=0, dtype=np.float64).astype(np.float32)
    radius = np.float32(np.sqrt(np.square(c, dtype=np.float64).sum(axis=1).max(initial=0.0)))
    c = c / max(np.float32(2.0) * radius, _DEGENERATE_RADIUS) + np.float32(0.5)
    return np.clip(c * np.float32(resolution), 0.0, resolution - 1, out=c)


class VoxelLayout(NamedTuple):
    """Which voxel each point falls in, as `voxel_means` reads it (`voxel_layout`)."""
    order: np.ndarray            # [N] the points sorted by voxel, in index order within one
    starts: np.ndarray           # [V] where each occupied voxel's points start in `order`
    counts: np.ndarray           # [V, 1] float32: how many points each holds
    cells: np.ndarray            # [V] the occupied voxels' flat indices x*R^2 + y*R + z, ascending


def voxel_layout(u: np.ndarray, resolution: int) -> VoxelLayout:
    """u [N, 3] from `normalize_coords` -> the voxel of each point: round(u), halves to even."""
    v = np.rint(u).astype(np.int64)
    flat = (v[:, 0] * resolution + v[:, 1]) * resolution + v[:, 2]
    order = np.argsort(flat, kind="stable")          # within a voxel, points in index order
    ranked = flat[order]
    starts = np.flatnonzero(np.r_[True, ranked[1:] != ranked[:-1]])
    counts = np.diff(np.r_[starts, len(ranked)]).astype(np.float32)
    return VoxelLayout(order, starts, counts[:, None], ranked[starts])


def voxel_means(parts: tuple, layout: VoxelLayout) -> np.ndarray:
    """The mean features of the points in each occupied voxel [V, C] (`model.pointops.avg_voxelize`).
    parts: features [N, C_i] that make the C channels together."""
    order, starts = layout.order, layout.starts
    sums = []
    for part in parts:
        if part.T.flags.c_contiguous and part.shape[1] > 1:      # channel-first in memory: sum along rows
            sums.append(np.add.reduceat(np.take(part.T, order, axis=1), starts, axis=1).T)
        else:
            sums.append(np.add.reduceat(part[order], starts, axis=0))
    sums = sums[0] if len(sums) == 1 else np.concatenate(sums, axis=1)
    return sums / layout.counts


def voxelize(parts: tuple, u: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """Average the features of the points in each voxel: (the occupied voxels' flat indices [V], ascending;
    their mean features [V, C]); the grid is zero elsewhere (`voxel_layout`, `voxel_means`)."""
    layout = voxel_layout(u, resolution)
    return layout.cells, voxel_means(parts, layout)


def _offsets(size: int) -> np.ndarray:
    """The flat offsets of the 27 taps of a 3x3x3 kernel in a grid of side `size`, kernel order (x, y, z)."""
    d = np.arange(3)
    return ((d[:, None, None] * size + d[None, :, None]) * size + d[None, None, :]).reshape(27)


def conv3d_sparse(cells: np.ndarray, values: np.ndarray, weight: np.ndarray, bias: np.ndarray,
                  resolution: int) -> np.ndarray:
    """3x3x3 convolution (padding 1) of a grid that is zero but at `cells`.

    cells [V] flat voxel indices (unique); values [V, C_in]; weight [27, C_in, C_out] (`conv_weight`,
    layout "scatter"); bias [C_out]. Returns the dense output [R, R, R, C_out]. Each occupied voxel
    scatters its 27 products into a padded grid: V·27 products instead of R^3·27 (voxelised point
    clouds leave most of the grid empty).
    """
    r, s = resolution, resolution + 2
    c_out = bias.shape[0]
    x, rest = np.divmod(cells, r * r)
    y, z = np.divmod(rest, r)
    base = ((x + 2) * s + (y + 2)) * s + (z + 2)     # the cell, padded by 1, less the kernel centre's shift
    products = np.matmul(values, weight)             # [27, V, C_out]: one contiguous block per tap
    out = np.zeros((s * s * s, c_out), np.float32)
    for k, off in enumerate(_offsets(s)):            # out[v] += W_k · in[v + k - 1]: v = cell + 1 - k
        out[base - off] += products[k]
    out = out.reshape(s, s, s, c_out)[1:-1, 1:-1, 1:-1]
    out += bias
    return out


def conv3d_dense(grid: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """3x3x3 convolution (padding 1) of a dense grid, as nine matrix products over one copy.

    grid [R, R, R, C_in]; weight [9, 3*C_in, C_out] (`conv_weight`, layout "dense"), bias [C_out].
    Returns [R, R, R, C_out]. In the padded grid flattened to rows of C_in, a voxel's three z-taps are
    three consecutive rows: one copy makes each row hold them ([S^3, 3*C_in], S = R + 2), and then every
    (x, y) tap is a contiguous slice of it, shifted by x*S^2 + y*S. Output row v holds voxel
    (v // S^2, v // S % S, v % S); rows with y or z >= R are computed and dropped. On 2 CPU threads this
    took 0.66 of the time of a full im2col at R = 16 (the same at R = 8), with a fifth of its memory.
    """
    r, c_in = grid.shape[0], grid.shape[3]
    s = r + 2
    padded = np.zeros((s * s * s, c_in), np.float32)
    padded.reshape(s, s, s, c_in)[1:-1, 1:-1, 1:-1] = grid
    z_taps = np.ascontiguousarray(as_strided(padded, shape=(s ** 3 - 2, 3 * c_in),
                                             strides=(padded.strides[0], padded.strides[1]), writeable=False))
    rows = (r - 1) * s * s + (r - 1) * s + r
    out = np.empty((r * s * s, weight.shape[2]), np.float32)
    acc = out[:rows]
    for k in range(9):
        off = (k // 3) * s * s + (k % 3) * s
        if k == 0:
            np.matmul(z_taps[off:off + rows], weight[k], out=acc)
        else:
            acc += z_taps[off:off + rows] @ weight[k]
    out = out.reshape(r, s, s, -1)[:, :r, :r]
    out += bias
    return out


def conv_weight(weight: np.ndarray, layout: str) -> np.ndarray:
    """A torch Conv3d weight [C_out, C_in, 3, 3, 3] as `conv3d_sparse` ("scatter": [27, C_in, C_out],
    taps in (x, y, z) order) or `conv3d_dense` ("dense": [9, 3*C_in, C_out], (x, y) taps of (z, C_in) rows)
    reads it."""
    c_out, c_in = weight.shape[:2]
    taps = weight.reshape(c_out, c_in, 27).transpose(2, 1, 0)          # [27, C_in, C_out]
    return np.ascontiguousarray(taps if layout == "scatter" else taps.reshape(9, 3 * c_in, c_out))


def trilinear_corners(u: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """u [N, 3] -> the 8 grid corners around each point (flat indices [8, N]) and their trilinear
    weights [8, N, 1], corners in (x, y, z) order, low before high (`model.pointops.trilinear_devoxelize`)."""
    r = resolution
    lo = np.floor(u)
    frac = u - lo
    lo = lo.astype(np.int64)
    hi = np.minimum(lo + 1, r - 1)
    index, weight = [], []
    for cx in range(2):
        ix, wx = (hi[:, 0], frac[:, 0]) if cx else (lo[:, 0], 1 - frac[:, 0])
        for cy in range(2):
            iy, wy = (hi[:, 1], frac[:, 1]) if cy else (lo[:, 1], 1 - frac[:, 1])
            for cz in range(2):
                iz, wz = (hi[:, 2], frac[:, 2]) if cz else (lo[:, 2], 1 - frac[:, 2])
                index.append((ix * r + iy) * r + iz)
                weight.append(wx * wy * wz)
    return np.stack(index), np.stack(weight)[:, :, None]


def devoxelize(grid: np.ndarray, corners: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """grid [R, R, R, C] at the points whose `trilinear_corners` are given -> [N, C]."""
    index, weight = corners
    flat = grid.reshape(-1, grid.shape[3])
    out = flat[index[0]]
    out *= weight[0]
    for k in range(1, len(index)):
        corner = flat[index[k]]
        corner *= weight[k]
        out += corner
    return out


def trilinear_devoxelize(grid: np.ndarray, u: np.ndarray) -> np.ndarray:
    """grid [R, R, R, C] at the points u [N, 3] (voxel i at coordinate i) -> [N, C]
    (`model.pointops.trilinear_devoxelize`)."""
    return devoxelize(grid, trilinear_corners(u, grid.shape[0]))


def furthest_point_sample(coords: np.ndarray, num_centers: int) -> np.ndarray:
    """coords [N, 3] -> indices [M] of well-spread points (`model.pointops.furthest_point_sample`):
    point 0 first, then each next the furthest from those chosen, ties to the lowest index."""
    n = coords.shape[0]
    xyz = np.ascontiguousarray(coords.T)             # [3, N]: each step works on whole rows
    dist = np.full(n, 1e38, np.float32)
    diff = np.empty_like(xyz)
    d2 = np.empty(n, np.float32)
    picked = np.zeros(num_centers, np.int64)
    i = 0
    for m in range(1, num_centers):
        np.subtract(xyz, xyz[:, i:i + 1], out=diff)
        np.square(diff, out=diff)
        np.add(diff[0], diff[1], out=d2)
        d2 += diff[2]
        np.minimum(dist, d2, out=dist)
        i = int(dist.argmax())
        picked[m] = i
    return picked


def squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a [M, 3], b [N, 3] -> [M, N] squared distances from coordinate differences, summed x, y, z."""
    at, bt = np.ascontiguousarray(a.T), np.ascontiguousarray(b.T)      # whole rows: vectorised loops
    d = np.subtract.outer(at[0], bt[0])
    np.square(d, out=d)
    t = np.subtract.outer(at[1], bt[1])
    d += np.square(t, out=t)
    np.subtract.outer(at[2], bt[2], out=t)
    d += np.square(t, out=t)
    return d


def ball_query(centers: np.ndarray, coords: np.ndarray, radius: float, num_neighbors: int) -> np.ndarray:
    """centers [M, 3], coords [N, 3] -> idx [M, K]: the first K points (index order) with squared
    distance < radius^2, the rest filled with the first found (0 if none) (`model.pointops.ball_query`)."""
    n = coords.shape[0]
    idx = np.empty((len(centers), num_neighbors), np.int64)
    step = max(1, CHUNK // max(n, 1))
    for s in range(0, len(centers), step):                      # [M, N] tables a chunk of centres at a time
        inside = squared_distances(centers[s:s + step], coords) < np.float32(radius * radius)
        rows, cols = np.nonzero(inside)                          # row by row, each row's points in index order
        counts = np.bincount(rows, minlength=len(inside))
        starts = np.cumsum(counts) - counts
        rank = np.arange(len(rows)) - starts[rows]               # the how-many-th found of its centre
        keep = rank < num_neighbors
        first = np.zeros(len(inside), np.int64)
        found = counts > 0
        first[found] = cols[starts[found]]
        block = idx[s:s + len(inside)]
        block[:] = first[:, None]
        block[rows[keep], rank[keep]] = cols[keep]
    return idx


def three_nn(fine: np.ndarray, coarse: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """fine [Nf, 3], coarse [Nc, 3] -> (the 3 nearest coarse points of each fine one [k, Nf], all of them
    when fewer; their inverse squared-distance weights [Nf, k]) (`model.pointops.three_nn_interpolate`)."""
    step = max(1, CHUNK // coarse.shape[0])
    if fine.shape[0] > step:                     # [Nf, Nc] tables a chunk of fine points at a time
        parts = [three_nn(fine[s:s + step], coarse) for s in range(0, fine.shape[0], step)]
        return np.concatenate([p[0] for p in parts], axis=1), np.concatenate([p[1] for p in parts])
    d2 = squared_distances(fine, coarse)
    rows = np.arange(fine.shape[0])
    near, dist = [], []
    for _ in range(min(3, coarse.shape[0])):     # three argmin passes: faster than a partition of every row
        i = d2.argmin(axis=1)
        near.append(i)
        dist.append(d2[rows, i])
        d2[rows, i] = np.inf
    inv = 1.0 / np.clip(np.stack(dist, axis=1), 1e-10, 1e10)
    return np.stack(near), inv / inv.sum(axis=1, keepdims=True)


def interpolate(coarse_feats: np.ndarray, nn: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """coarse_feats [Nc, C] at the fine points whose `three_nn` are given -> [Nf, C]."""
    near, w = nn
    out = coarse_feats[near[0]] * w[:, :1]
    for k in range(1, len(near)):
        out += coarse_feats[near[k]] * w[:, k:k + 1]
    return out


def three_nn_interpolate(fine: np.ndarray, coarse: np.ndarray, coarse_feats: np.ndarray) -> np.ndarray:
    """fine [Nf, 3], coarse [Nc, 3], coarse_feats [Nc, C] -> [Nf, C]: inverse squared-distance weights
    over the 3 nearest coarse points, all of them when fewer (`model.pointops.three_nn_interpolate`)."""
    return interpolate(coarse_feats, three_nn(fine, coarse))
