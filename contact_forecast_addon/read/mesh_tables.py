"""Area tables of meshes, for sampling large scenes by area without reading every triangle each time
(numpy only, no bpy).

A `MeshTable` is built once per mesh data (in the mesh's own coordinates) and kept while that mesh is
unchanged (scene_points.py keeps them). It holds the vertices and triangles, the running sum of
triangle areas, and for each block of BLOCK consecutive triangles its bounding box, area and longest
triangle. Sampling an instance of it within a sphere then costs what is near the sphere:

- blocks are culled by their boxes against the sphere taken into the mesh's coordinates;
- blocks whose triangles are small next to the sphere are sampled by drawing: an (instance, block)
  pair by its area times the instance's largest area scale, a triangle by its area, a point uniform
  in it, kept when it lies in the sphere and, under a non-uniform scale, with the probability of the
  triangle's own world area against that bound. Only the drawn triangles' vertices are read.
- blocks with triangles as large as the sphere go to the sphere sampler's exact path (surface_sampler.py).

Meshes from modelling and subdivision keep nearby triangles near each other in index order, so
blocks are compact; where they are not, drawing rejects more and stays correct.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BLOCK = 4096                 # triangles per block
LARGE = 0.25                 # a block with a triangle wider than this share of the radius is sampled exactly
FAR = 1e10                   # a coordinate beyond this is a bad value, not geometry
MAX_DRAWS = 1 << 20          # draws per round, whatever the acceptance


@dataclass
class MeshTable:
    vertices: np.ndarray     # [V, 3] float32, the mesh's coordinates
    triangles: np.ndarray    # [F, 3] int32, only triangles whose vertices are all finite
    cum_area: np.ndarray     # [F] float64, running sum of triangle areas
    block_lo: np.ndarray     # [B, 3] float64 per block: box corners,
    block_hi: np.ndarray
    block_area: np.ndarray   # [B] its area,
    block_width: np.ndarray  # [B] the widest triangle's largest box side
    bad: bool                # some vertices were NaN, infinite or absurdly far: their triangles left out

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.vertices, self.triangles, self.cum_area, self.block_lo,
                                      self.block_hi, self.block_area, self.block_width))

    def block_range(self, b: int) -> tuple[int, int]:
        return b * BLOCK, min((b + 1) * BLOCK, len(self.triangles))


def build_table(vertices: np.ndarray, triangles: np.ndarray) -> MeshTable:
    """The table of a mesh: vertices [V, 3], triangles [F, 3] vertex indices."""
    co = np.ascontiguousarray(vertices, np.float32).reshape(-1, 3)
    tris = np.ascontiguousarray(triangles, np.int32).reshape(-1, 3)
    finite = (np.abs(co) < FAR).all(axis=1)        # False for NaN; Blender stores inf as FLT_MAX
    bad = not finite.all()
    if bad:
        tris = tris[finite[tris].all(axis=1)]
    n = len(tris)
    blocks = -(-n // BLOCK)
    area = np.empty(n, np.float64)
    lo = np.empty((n, 3), np.float32)
    hi = np.empty((n, 3), np.float32)
    step = 1 << 20
    for s in range(0, n, step):                    # in slices: transient memory stays bounded
        t = tris[s:s + step]
        v0, v1, v2 = co[t[:, 0]], co[t[:, 1]], co[t[:, 2]]
        area[s:s + step] = 0.5 * np.linalg.norm(np.cross(v1 - v0, v2 - v0), axis=1)
        lo[s:s + step] = np.minimum(np.minimum(v0, v1), v2)
        hi[s:s + step] = np.maximum(np.maximum(v0, v1), v2)
    width = (hi - lo).max(axis=1) if n else np.zeros(0, np.float32)
    pad = blocks * BLOCK - n
    if pad:
        lo = np.concatenate([lo, np.repeat(lo[-1:], pad, 0)])
        hi = np.concatenate([hi, np.repeat(hi[-1:], pad, 0)])
        width = np.concatenate([width, np.zeros(pad, np.float32)])
    block_area = np.add.reduceat(area, np.arange(0, n, BLOCK)) if n else np.zeros(0)
    return MeshTable(vertices=co, triangles=tris, cum_area=np.cumsum(area),
                     block_lo=lo.reshape(blocks, BLOCK, 3).min(axis=1).astype(np.float64),
                     block_hi=hi.reshape(blocks, BLOCK, 3).max(axis=1).astype(np.float64),
                     block_area=block_area, block_width=width.reshape(blocks, BLOCK).max(axis=1).astype(np.float64),
                     bad=bad)


@dataclass
class Placement:
    """One instance of a table in the world, relative to the sphere's centre."""
    table: MeshTable
    linear: np.ndarray       # [3, 3] float64, the instance's matrix without translation
    offset: np.ndarray       # [3] float64, its translation minus the sphere's centre
    name: str


def near_blocks(place: Placement, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of `place` that may reach into the sphere, split into (drawn, exact) block indices."""
    table = place.table
    if not len(table.block_area):
        return np.zeros(0, int), np.zeros(0, int)
    inverse = np.linalg.inv(place.linear)
    centre = inverse @ -place.offset                # the sphere's centre in the mesh's coordinates
    half = radius * np.linalg.norm(inverse, axis=1)  # the box around the sphere taken there
    near = ((table.block_lo <= centre + half) & (table.block_hi >= centre - half)).all(axis=1)
    near &= table.block_area > 0
    widest = np.linalg.svd(place.linear, compute_uv=False)[0] * table.block_width
    large = widest > LARGE * radius
    return np.flatnonzero(near & ~large), np.flatnonzero(near & large)


def exact_triangles(place: Placement, blocks: np.ndarray):
    """World-space corners (relative to the centre) of the triangles of `blocks`, for the exact path."""
    table = place.table
    tris = np.concatenate([table.triangles[slice(*table.block_range(int(b)))] for b in blocks])
    return tuple(table.vertices[tris[:, k]].astype(np.float64) @ place.linear.T + place.offset for k in range(3))


def draw_points(places: list[Placement], blocks: list[np.ndarray], radius: float, count: int,
                rng: np.random.Generator, max_rounds: int = 12) -> tuple[np.ndarray, float, list[int]]:
    """Up to `count` points [K, 3] uniform per world area over the given blocks' surfaces inside the
    sphere, the estimated world area there, and the indices of the placements points came from."""
    pair_place = np.concatenate([np.full(len(b), i) for i, b in enumerate(blocks)]).astype(int)
    pair_block = np.concatenate(blocks).astype(int)
    scale = []                                       # per placement: largest area scale, exact or not
    for p in places:
        s = np.linalg.svd(p.linear, compute_uv=False)
        scale.append((s[0] * s[1], abs(s[0] - s[2]) <= 1e-9 * s[0]))
    weight = np.concatenate([places[i].table.block_area[b] * scale[i][0] for i, b in enumerate(blocks)])
    total = float(weight.sum())
    if not len(weight) or total <= 0:
        return np.zeros((0, 3)), 0.0, []
    cdf = np.cumsum(weight) / total
    accepted, tried, kept, used = [], 0, 0, set()
    draws = max(2 * count, 256)
    for _ in range(max_rounds):
        pair = np.minimum(np.searchsorted(cdf, rng.random(draws), side="right"), len(cdf) - 1)
        u = rng.random((draws, 3))
        points = np.empty((draws, 3))
        keep = np.zeros(draws, bool)
        for i in np.unique(pair_place[pair]):
            mine = np.flatnonzero(pair_place[pair] == i)
            points[mine], keep[mine] = _draw_on(places[i], pair_block[pair[mine]], u[mine], scale[i], radius, rng)
            if keep[mine].any():
                used.add(int(i))
        tried += draws
        got = points[keep]
        accepted.append(got)
        kept += len(got)
        if kept >= count:
            break
        rate = max(kept / tried, 1e-6)
        draws = int(min(MAX_DRAWS, max(256, 1.2 * (count - kept) / rate)))
    area = total * kept / tried
    return np.concatenate(accepted)[:count], area, sorted(used)


def _draw_on(place: Placement, block: np.ndarray, u: np.ndarray, scale, radius: float, rng):
    """Points drawn on one placement's blocks (u [K, 3] uniform numbers); (points [K, 3], kept [K])."""
    table = place.table
    start = np.minimum(block * BLOCK, len(table.cum_area)) - 1
    below = np.where(start >= 0, table.cum_area[np.maximum(start, 0)], 0.0)
    end = np.minimum((block + 1) * BLOCK, len(table.cum_area)) - 1
    target = below + u[:, 0] * (table.cum_area[end] - below)
    tri = np.minimum(np.searchsorted(table.cum_area, target, side="right"), end)
    corners = table.triangles[tri]
    v0, v1, v2 = (table.vertices[corners[:, k]].astype(np.float64) for k in range(3))
    a, b = u[:, 1], u[:, 2]
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    e1, e2 = v1 - v0, v2 - v0
    points = (v0 + a[:, None] * e1 + b[:, None] * e2) @ place.linear.T + place.offset
    keep = np.einsum("ij,ij->i", points, points) <= radius * radius
    bound, uniform = scale
    if not uniform:
        # The triangle's world area over its own area is |cof(A) n| for its unit normal n: kept with
        # that share of the bound the pair was drawn by.
        normal = np.cross(e1, e2)
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        cofactor = np.linalg.det(place.linear) * np.linalg.inv(place.linear).T
        ratio = np.linalg.norm(normal @ cofactor.T, axis=1) / bound
        keep &= rng.random(len(points)) < ratio
    return points, keep
