"""Scene point clouds: points on the visible faces of a scene's solid boxes, and point look-ups.

Points are spread by area at about 2 cm spacing (one jittered sample per 2 cm cell of every face,
~2500 per m^2), like a depth-fused or voxel-downsampled scan. Faces hidden inside or against
another solid, and anything outside the building, get no points.

World frame: Z up, metres. Points are float32 [M, 3].
"""
from __future__ import annotations

import numpy as np

from .scenes import Scene

SPACING = 0.02


def _face_points(lo, hi, axis, coord, rng, spacing, region_lo, region_hi):
    """Jittered-grid samples on the face of box [lo, hi] perpendicular to `axis` at `coord`."""
    u, v = [a for a in range(3) if a != axis]
    a0, a1 = max(lo[u], region_lo[u]), min(hi[u], region_hi[u])
    b0, b1 = max(lo[v], region_lo[v]), min(hi[v], region_hi[v])
    if a1 - a0 < 1e-6 or b1 - b0 < 1e-6 or not (region_lo[axis] <= coord <= region_hi[axis]):
        return np.zeros((0, 3))
    # Cells on a global lattice (so neighbouring faces tile), one random point in each.
    i0, i1 = int(np.floor(a0 / spacing)), int(np.ceil(a1 / spacing))
    j0, j1 = int(np.floor(b0 / spacing)), int(np.ceil(b1 / spacing))
    ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="ij")
    pu = (ii.ravel() + rng.random(ii.size)) * spacing
    pv = (jj.ravel() + rng.random(ii.size)) * spacing
    keep = (pu >= a0) & (pu <= a1) & (pv >= b0) & (pv <= b1)
    p = np.empty((int(keep.sum()), 3))
    p[:, axis] = coord
    p[:, u], p[:, v] = pu[keep], pv[keep]
    return p


def sample_box_surfaces(scene: Scene, rng: np.random.Generator, region_lo=None, region_hi=None,
                        spacing: float = SPACING) -> np.ndarray:
    """Points [M, 3] float32 on the scene's visible surfaces inside the region box."""
    w, d = scene.size
    inner_lo = np.array((0.0, 0.0, 0.0))
    inner_hi = np.array((w, d, scene.ceiling))
    rlo = inner_lo - 1e-6 if region_lo is None else np.maximum(region_lo, inner_lo - 1e-6)
    rhi = inner_hi + 1e-6 if region_hi is None else np.minimum(region_hi, inner_hi + 1e-6)
    pts, owner = [], []
    for k, (lo, hi) in enumerate(zip(scene.lo, scene.hi)):
        for axis in range(3):
            for coord in (lo[axis], hi[axis]):
                q = _face_points(lo, hi, axis, coord, rng, spacing, rlo, rhi)
                pts.append(q)
                owner.append(np.full(len(q), k))
    p, owner = np.concatenate(pts), np.concatenate(owner)
    # A face is hidden where it lies inside or against another solid (2 mm tolerance): the floor
    # under a sofa, the underside of a box, a wall face behind a cabinet.
    p = p[~_hidden(p, owner, scene.lo - 0.002, scene.hi + 0.002)]
    return p.astype(np.float32)


def _hidden(p, owner, lo, hi):
    """[M] bool: inside a box (grown) other than the one the point was sampled on."""
    order = np.argsort(p[:, 0])
    xs = p[order, 0]
    hidden = np.zeros(len(p), bool)
    for k in range(len(lo)):
        a, b = np.searchsorted(xs, lo[k, 0]), np.searchsorted(xs, hi[k, 0])
        if a >= b:
            continue
        idx = order[a:b]
        q = p[idx]
        inside = np.all((q > lo[k]) & (q < hi[k]), 1) & (owner[idx] != k)
        hidden[idx[inside]] = True
    return hidden


def near_path(points: np.ndarray, centres: np.ndarray, radius: float, voxel: float = 0.2) -> np.ndarray:
    """[M] bool: within `radius` (3D) of any centre [K, 3]. Whole voxels are decided at once;
    only points in voxels straddling the boundary are tested one by one."""
    centres = np.asarray(centres, np.float64)
    cells = np.floor(points / voxel).astype(np.int64)
    lo = cells.min(0)
    cells -= lo
    span = cells.max(0) + 1
    flat = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]      # 1-D keys sort fast
    uk, inverse = np.unique(flat, return_inverse=True)
    uk3 = np.stack([uk // (span[1] * span[2]), (uk // span[2]) % span[1], uk % span[2]], -1) + lo
    mid = (uk3 + 0.5) * voxel
    dmin = np.full(len(uk), np.inf)
    for c in np.array_split(centres, max(1, len(centres) // 64)):
        dmin = np.minimum(dmin, np.sqrt(((mid[:, None] - c[None]) ** 2).sum(-1)).min(1))
    half = 0.5 * voxel * np.sqrt(3.0)
    inside_v, outside_v = dmin + half <= radius, dmin - half > radius
    keep = inside_v[inverse]
    edge = np.nonzero(~inside_v[inverse] & ~outside_v[inverse])[0]
    r2 = radius * radius
    for part in np.array_split(edge, max(1, len(edge) // 20000)):
        if len(part) == 0:
            continue
        p = points[part].astype(np.float64)
        near = np.zeros(len(part), bool)
        for c in np.array_split(centres, max(1, len(centres) // 64)):
            near |= (((p[:, None] - c[None]) ** 2).sum(-1) <= r2).any(1)
        keep[part] = near
    return keep


def nearest_point_index(points: np.ndarray, queries: np.ndarray, max_dist: float = 0.06) -> np.ndarray:
    """Index [Q] of the nearest point to each query [Q, 3] within max_dist (else -1)."""
    if len(queries) == 0 or len(points) == 0:
        return -np.ones(len(queries), int)
    cell = max_dist
    key = lambda c: (c[..., 0] * 73856093) ^ (c[..., 1] * 19349663) ^ (c[..., 2] * 83492791)  # noqa: E731
    pc = np.floor(points / cell).astype(np.int64)
    pk = key(pc)
    order = np.argsort(pk, kind="stable")
    sk = pk[order]
    qc = np.floor(queries / cell).astype(np.int64)
    best = np.full(len(queries), np.inf)
    best_i = -np.ones(len(queries), int)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                k = key(qc + (dx, dy, dz))
                a, b = np.searchsorted(sk, k, "left"), np.searchsorted(sk, k, "right")
                m = int((b - a).max(initial=0))
                if m == 0:
                    continue
                idx = a[:, None] + np.arange(m)[None]
                valid = idx < b[:, None]
                cand = order[np.minimum(idx, len(order) - 1)]
                d = np.linalg.norm(points[cand] - queries[:, None], axis=-1)
                d = np.where(valid, d, np.inf)
                j = d.argmin(1)
                dj = d[np.arange(len(queries)), j]
                better = dj < best
                best[better] = dj[better]
                best_i[better] = cand[np.arange(len(queries)), j][better]
    best_i[best > max_dist] = -1
    return best_i
