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
    block_lo, block_hi = np.empty((blocks, 3)), np.empty((blocks, 3))
    block_width = np.empty(blocks)
    step = 256 * BLOCK
    for s in range(0, n, step):                    # in slices of whole blocks: transient memory stays bounded
        t = tris[s:s + step]
        bs = slice(s // BLOCK, (s + len(t) + BLOCK - 1) // BLOCK)
        v = [co[t[:, k]] for k in range(3)]
        cx, cy, cz = _cross(v[1] - v[0], v[2] - v[0])
        area[s:s + len(t)] = 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz)
        width = np.zeros(len(t), np.float32)
        for k in range(3):                         # per axis: reductions along contiguous rows are fast
            c0, c1, c2 = v[0][:, k], v[1][:, k], v[2][:, k]
            lo, hi = np.minimum(np.minimum(c0, c1), c2), np.maximum(np.maximum(c0, c1), c2)
            np.maximum(width, hi - lo, out=width)
            block_lo[bs, k] = _per_block(lo, np.minimum)
            block_hi[bs, k] = _per_block(hi, np.maximum)
        block_width[bs] = _per_block(width, np.maximum)
    block_area = np.add.reduceat(area, np.arange(0, n, BLOCK)) if n else np.zeros(0)
    return MeshTable(vertices=co, triangles=tris, cum_area=np.cumsum(area), block_lo=block_lo, block_hi=block_hi,
                     block_area=block_area, block_width=block_width, bad=bad)


def _per_block(values: np.ndarray, reduce) -> np.ndarray:
    """`reduce` (np.minimum or np.maximum) over each block of BLOCK values (the last one may be short)."""
    return reduce.reduceat(values, np.arange(0, len(values), BLOCK))


def quad_triangles(corner_verts: np.ndarray, polygon_of_triangle: np.ndarray, co: np.ndarray,
                   faces: int) -> np.ndarray | None:
    """Triangles [F, 3] of a mesh whose faces have 3 or 4 corners, in face order, from its corner
    vertices and the face of each of its loop triangles (fast to read, where Blender's own loop
    triangles are not); a quad is split along the diagonal that lies inside it. None when a face has
    more than 4 corners."""
    sides = np.bincount(polygon_of_triangle, minlength=faces) + 2
    if len(sides) and sides.max() > 4:
        return None
    if not len(sides) or (sides == 3).all():
        return corner_verts.reshape(-1, 3).astype(np.int32)
    if (sides == 4).all():
        quads = corner_verts.reshape(-1, 4)
        starts = None
    else:
        starts = np.concatenate([[0], np.cumsum(sides)[:-1]])
        quads = corner_verts[starts[sides == 4, None] + np.arange(4)]
    tris = np.empty((2 * len(quads), 3), np.int32)
    tris[0::2], tris[1::2] = quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]
    step = 1 << 20
    for s in range(0, len(quads), step):       # a quad concave at its corner 0 or 2 is split along 1-3
        q = quads[s:s + step]
        p0, p1, p2, p3 = (co[q[:, k]] for k in range(4))
        with np.errstate(over="ignore", invalid="ignore"):    # bad vertices: their triangles go later
            concave = np.flatnonzero(_normals_dot(p0, p1, p2, p3) < 0) + s
        if len(concave):
            tris[2 * concave] = quads[concave][:, [1, 2, 3]]
            tris[2 * concave + 1] = quads[concave][:, [1, 3, 0]]
    if starts is None:
        return tris
    out = np.empty((len(polygon_of_triangle), 3), np.int32)
    is_quad = sides[polygon_of_triangle] == 4
    out[is_quad] = tris
    tri_faces = np.flatnonzero(sides == 3)
    out[~is_quad] = corner_verts[starts[tri_faces, None] + np.arange(3)]
    return out


def _normals_dot(p0, p1, p2, p3) -> np.ndarray:
    """(p1 - p0) x (p2 - p0) . (p2 - p0) x (p3 - p0): negative where the quad p0..p3 is concave at p0 or p2."""
    a, b, c = p1 - p0, p2 - p0, p3 - p0
    n1 = _cross(a, b)
    n2 = _cross(b, c)
    return n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2]


def _cross(a: np.ndarray, b: np.ndarray) -> tuple:
    """Row-wise a x b as its three components (faster than np.cross on millions of rows)."""
    return (a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


@dataclass
class Placements:
    """Instances of one table in the world, relative to the sphere's centre."""
    table: MeshTable
    linear: np.ndarray       # [I, 3, 3] float64, each instance's matrix without translation
    offset: np.ndarray       # [I, 3] float64, its translation minus the sphere's centre
    names: list              # [I] the object each instance is reported as


def near_blocks(group: Placements, radius: float) -> tuple[tuple, tuple]:
    """The (instance, block) pairs of `group` that may reach into the sphere, split into those to draw
    on and those for the exact path: ((instances, blocks), (instances, blocks)), index arrays."""
    table = group.table
    inverse = np.linalg.inv(group.linear)
    centre = -np.einsum("ijk,ik->ij", inverse, group.offset)   # the sphere's centre in the mesh's coordinates
    half = radius * np.linalg.norm(inverse, axis=2)            # the box around the sphere taken there
    near = ((table.block_lo[None] <= (centre + half)[:, None]) & (table.block_hi[None] >= (centre - half)[:, None]))
    near = near.all(axis=2) & (table.block_area > 0)[None]
    widest = np.linalg.svd(group.linear, compute_uv=False)[:, :1] * table.block_width[None]
    large = widest > LARGE * radius
    return np.nonzero(near & ~large), np.nonzero(near & large)


def exact_triangles(group: Placements, instances: np.ndarray, blocks: np.ndarray):
    """World-space corners (relative to the centre) of the triangles of the given (instance, block)
    pairs, for the exact path."""
    table = group.table
    tris, owner = [], []
    for i, b in zip(instances, blocks):
        t = table.triangles[b * BLOCK:(b + 1) * BLOCK]
        tris.append(t)
        owner.append(np.full(len(t), i))
    tris, owner = np.concatenate(tris), np.concatenate(owner)
    linear, offset = group.linear[owner], group.offset[owner]
    return tuple(np.einsum("kij,kj->ki", linear, table.vertices[tris[:, k]].astype(np.float64)) + offset
                 for k in range(3))


def draw_points(groups: list[Placements], pairs: list[tuple], radius: float, count: int,
                rng: np.random.Generator, max_rounds: int = 12) -> tuple[np.ndarray, float, set]:
    """Up to `count` points [K, 3] uniform per world area over the (instance, block) pairs' surfaces
    inside the sphere (pairs[g] for groups[g]), the estimated world area there, and the names of the
    objects points came from."""
    bound, cofactor, uniform = [], [], []
    for g in groups:
        sv = np.linalg.svd(g.linear, compute_uv=False)
        bound.append(sv[:, 0] * sv[:, 1])                       # the largest area scale
        uniform.append(np.abs(sv[:, 0] - sv[:, 2]) <= 1e-9 * sv[:, 0])
        cofactor.append(np.linalg.det(g.linear)[:, None, None] * np.transpose(np.linalg.inv(g.linear), (0, 2, 1)))
    weight = np.concatenate([g.table.block_area[b] * bound[k][i] for k, (g, (i, b)) in enumerate(zip(groups, pairs))])
    pair_group = np.concatenate([np.full(len(i), k) for k, (i, _) in enumerate(pairs)])
    total = float(weight.sum())
    if not len(weight) or total <= 0:
        return np.zeros((0, 3)), 0.0, set()
    cdf = np.cumsum(weight) / total
    first = np.concatenate([[0], np.cumsum([len(i) for i, _ in pairs])])
    accepted, tried, kept, used = [], 0, 0, set()
    draws = max(2 * count, 256)
    for _ in range(max_rounds):
        pair = np.minimum(np.searchsorted(cdf, rng.random(draws), side="right"), len(cdf) - 1)
        u = rng.random((draws, 4))
        points = np.empty((draws, 3))
        keep = np.zeros(draws, bool)
        for k in np.unique(pair_group[pair]):
            mine = np.flatnonzero(pair_group[pair] == k)
            local = pair[mine] - first[k]
            inst, block = pairs[k][0][local], pairs[k][1][local]
            g = groups[k]
            points[mine], keep[mine] = _draw_on(g, inst, block, u[mine], radius)
            sheared = keep[mine] & ~uniform[k][inst]
            if sheared.any():
                # The triangle's world area over its own area is |cof(A) n| for its unit normal n: kept
                # with that share of the bound the pair was drawn by.
                normal = _unit_normals(g.table, g.table.triangles[_triangle_of(g.table, block, u[mine, 0])])
                ratio = np.linalg.norm(np.einsum("kij,kj->ki", cofactor[k][inst], normal), axis=1) / bound[k][inst]
                keep[mine] &= ~sheared | (u[mine, 3] < ratio)
            used.update(g.names[i] for i in np.unique(inst[keep[mine]]))
        tried += draws
        got = points[keep]
        accepted.append(got)
        kept += len(got)
        if kept >= count:
            break
        rate = max(kept / tried, 1e-6)
        draws = int(min(MAX_DRAWS, max(256, 1.2 * (count - kept) / rate)))
    return np.concatenate(accepted)[:count], total * kept / tried, used


def _triangle_of(table: MeshTable, block: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The triangle of each block drawn by its area (u uniform in [0, 1))."""
    n = len(table.cum_area)
    before = np.minimum(block * BLOCK, n) - 1
    below = np.where(before >= 0, table.cum_area[np.maximum(before, 0)], 0.0)
    end = np.minimum((block + 1) * BLOCK, n) - 1
    target = below + u * (table.cum_area[end] - below)
    return np.minimum(np.searchsorted(table.cum_area, target, side="right"), end)


def _unit_normals(table: MeshTable, corners: np.ndarray) -> np.ndarray:
    v0, v1, v2 = (table.vertices[corners[:, k]].astype(np.float64) for k in range(3))
    normal = np.cross(v1 - v0, v2 - v0)
    return normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)


def _draw_on(group: Placements, inst: np.ndarray, block: np.ndarray, u: np.ndarray, radius: float):
    """Points drawn on one group's (instance, block) pairs (u [K, 4] uniform numbers); (points, in the sphere)."""
    table = group.table
    corners = table.triangles[_triangle_of(table, block, u[:, 0])]
    v0, v1, v2 = (table.vertices[corners[:, k]].astype(np.float64) for k in range(3))
    a, b = u[:, 1], u[:, 2]
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    local = v0 + a[:, None] * (v1 - v0) + b[:, None] * (v2 - v0)
    points = np.einsum("kij,kj->ki", group.linear[inst], local) + group.offset[inst]
    return points, np.einsum("ij,ij->i", points, points) <= radius * radius
