"""Area tables of meshes, for sampling large scenes by area without reading every triangle each time
(numpy only, no bpy).

A `MeshTable` is built once per mesh data (in the mesh's own coordinates) and kept while that mesh is
unchanged (scene_points.py keeps them). It holds the vertices and faces (triangles, or quads where
every face has 3 or 4 corners: a triangle is a quad with its last corner twice, and a quad counts as
the two triangles it splits into along the diagonal inside it), the running sum of face areas, and for
each block of BLOCK consecutive faces its bounding box, area and widest face. Sampling an instance of
it within a sphere then costs what is near the sphere:

- blocks are culled by their boxes against the sphere taken into the mesh's coordinates;
- blocks whose faces are small next to the sphere are sampled by drawing: an (instance, block) pair
  by its area times the instance's largest area scale, a face by its area, one of its triangles by
  theirs, a point uniform in it, kept when it lies in the sphere and, under a non-uniform scale, with
  the probability of the triangle's own world area against that bound. Only the drawn faces'
  vertices are read.
- blocks with faces as large as the sphere go to the sphere sampler's exact path (surface_sampler.py).

Meshes from modelling and subdivision keep nearby faces near each other in index order, so blocks
are compact; where they are not, drawing rejects more and stays correct.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BLOCK = 4096                 # faces per block
LARGE = 0.25                 # a block with a face wider than this share of the radius is sampled exactly
FAR = 1e10                   # a coordinate beyond this is a bad value, not geometry
MAX_DRAWS = 1 << 20          # draws per round, whatever the acceptance
SLICE = 256 * BLOCK          # faces a table is built from at a time: transient memory stays bounded


@dataclass
class MeshTable:
    vertices: np.ndarray     # [V, 3] float32, the mesh's coordinates
    faces: np.ndarray        # [F, 3] triangles or [F, 4] quads, int32; only faces whose vertices are finite
    split: np.ndarray        # [F] bool, quads: split along corners 1-3 (concave at 1 or 3), else along 0-2
    cum_area: np.ndarray     # [F] float64, running sum of face areas
    block_lo: np.ndarray     # [B, 3] float64 per block: box corners,
    block_hi: np.ndarray
    block_area: np.ndarray   # [B] its area,
    block_width: np.ndarray  # [B] the widest face's largest box side
    bad: bool                # some vertices were NaN, infinite or absurdly far: their faces left out

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.vertices, self.faces, self.split, self.cum_area, self.block_lo,
                                      self.block_hi, self.block_area, self.block_width))


def build_table(vertices: np.ndarray, faces: np.ndarray, threads: int = 1) -> MeshTable:
    """The table of a mesh: vertices [V, 3], faces [F, 3] (triangles) or [F, 4] (quads) vertex indices.
    Slices of whole blocks are filled on up to `threads` threads (numpy frees the interpreter lock
    for each slice's large array operations)."""
    co = np.ascontiguousarray(vertices, np.float32).reshape(-1, 3)
    faces = np.ascontiguousarray(faces, np.int32)
    faces = faces.reshape(-1, faces.shape[-1] if faces.ndim == 2 else 3)
    axes = [np.ascontiguousarray(co[:, k]) for k in range(3)]   # gathered per axis: np.take on one row each
    finite = (np.abs(axes[0]) < FAR) & (np.abs(axes[1]) < FAR) & (np.abs(axes[2]) < FAR)   # NaN too; inf: FLT_MAX
    bad = not finite.all()
    if bad:
        faces = faces[finite[faces].all(axis=1)]
    n = len(faces)
    blocks = -(-n // BLOCK)
    table = MeshTable(vertices=co, faces=faces, split=np.zeros(n, bool), cum_area=np.empty(n, np.float64),
                      block_lo=np.empty((blocks, 3)), block_hi=np.empty((blocks, 3)), block_area=np.zeros(0),
                      block_width=np.empty(blocks), bad=bad)
    starts = range(0, n, SLICE)
    if threads > 1 and len(starts) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(min(threads, len(starts))) as pool:
            list(pool.map(lambda s: _fill_slice(table, axes, s), starts))
    else:
        for s in starts:
            _fill_slice(table, axes, s)
    area = table.cum_area                          # face areas until here
    table.block_area = np.add.reduceat(area, np.arange(0, n, BLOCK)) if n else np.zeros(0)
    np.cumsum(area, out=area)
    return table


def _fill_slice(table: MeshTable, axes: list, s: int) -> None:
    """Face areas (into cum_area), quad splits and block boxes and widths of the faces s..s + SLICE."""
    f = table.faces[s:s + SLICE]
    sides = f.shape[1]
    bs = slice(s // BLOCK, (s + len(f) + BLOCK - 1) // BLOCK)
    corners = np.ascontiguousarray(f.T, dtype=np.intp)               # [sides, K]: np.take wants intp indices
    xyz = [np.take(axis, corners) for axis in axes]                  # 3 x [sides, K], rows contiguous
    v = [tuple(c[j] for c in xyz) for j in range(sides)]             # corner j: (x, y, z)
    n1 = _cross3(v[0], v[1], v[2])
    area = table.cum_area[s:s + len(f)]
    if sides == 3:
        area[:] = _norm_half(n1)
    else:
        n2 = _cross3(v[0], v[2], v[3])
        a, b = _norm_half(n1), _norm_half(n2)
        concave = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2] < 0
        if concave.any():
            c = np.flatnonzero(concave)
            pick = [tuple(x[c] for x in corner) for corner in v]
            a[c] = _norm_half(_cross3(pick[1], pick[2], pick[3]))
            b[c] = _norm_half(_cross3(pick[1], pick[3], pick[0]))
        table.split[s:s + len(f)] = concave
        area[:] = a + b
    width = np.zeros(len(f), np.float32)
    for k, c in enumerate(xyz):                # per axis: reductions along contiguous rows are fast
        lo, hi = c.min(axis=0), c.max(axis=0)
        np.maximum(width, hi - lo, out=width)
        table.block_lo[bs, k] = _per_block(lo, np.minimum)
        table.block_hi[bs, k] = _per_block(hi, np.maximum)
    table.block_width[bs] = _per_block(width, np.maximum)


def _cross3(p0: tuple, p1: tuple, p2: tuple) -> tuple:
    """(p1 - p0) x (p2 - p0) for points given per axis ((x, y, z) arrays each), as its components."""
    ax, ay, az = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    bx, by, bz = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _norm_half(c: tuple) -> np.ndarray:
    """Half the length of vectors given by their components (a cross product's: a triangle's area)."""
    return 0.5 * np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])


def face_triangles(table: MeshTable, faces: np.ndarray) -> np.ndarray:
    """The triangles [K, 2, 3] (or [K, 1, 3] for a triangle table) the given faces split into."""
    f = table.faces[faces]
    if f.shape[1] == 3:
        return f[:, None]
    f = np.where(table.split[faces, None], f[:, [1, 2, 3, 0]], f)      # split along 0-2 of these corners
    return np.stack([f[:, [0, 1, 2]], f[:, [0, 2, 3]]], axis=1)


def _per_block(values: np.ndarray, reduce) -> np.ndarray:
    """`reduce` (np.minimum or np.maximum) over each block of BLOCK values (the last one may be short)."""
    return reduce.reduceat(values, np.arange(0, len(values), BLOCK))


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
        t = face_triangles(table, np.arange(b * BLOCK, min((b + 1) * BLOCK, len(table.faces)))).reshape(-1, 3)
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
        u = rng.random((draws, 5))
        points = np.empty((draws, 3))
        keep = np.zeros(draws, bool)
        for k in np.unique(pair_group[pair]):
            mine = np.flatnonzero(pair_group[pair] == k)
            local = pair[mine] - first[k]
            inst, block = pairs[k][0][local], pairs[k][1][local]
            g = groups[k]
            points[mine], keep[mine], normal = _draw_on(g, inst, block, u[mine], radius)
            sheared = keep[mine] & ~uniform[k][inst]
            if sheared.any():
                # The triangle's world area over its own area is |cof(A) n| for its unit normal n: kept
                # with that share of the bound the pair was drawn by.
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


def _face_of(table: MeshTable, block: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The face of each block drawn by its area (u uniform in [0, 1))."""
    n = len(table.cum_area)
    before = np.minimum(block * BLOCK, n) - 1
    below = np.where(before >= 0, table.cum_area[np.maximum(before, 0)], 0.0)
    end = np.minimum((block + 1) * BLOCK, n) - 1
    target = below + u * (table.cum_area[end] - below)
    return np.minimum(np.searchsorted(table.cum_area, target, side="right"), end)


def _draw_on(group: Placements, inst: np.ndarray, block: np.ndarray, u: np.ndarray, radius: float):
    """Points drawn on one group's (instance, block) pairs (u [K, 5] uniform numbers): (points, whether
    in the sphere, the unit normals of the triangles drawn on, in the mesh's coordinates)."""
    table = group.table
    tris = face_triangles(table, _face_of(table, block, u[:, 0]))             # [K, 1 or 2, 3]
    corners = [table.vertices[tris[..., k]].astype(np.float64) for k in range(3)]   # [K, 1 or 2, 3] each
    cross = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    twice = np.linalg.norm(cross, axis=-1)                                    # [K, 1 or 2]
    if tris.shape[1] == 2:                                                    # a quad: a triangle by its area
        second = u[:, 4] * twice.sum(axis=1) >= twice[:, 0]
    else:
        second = np.zeros(len(u), bool)
    pick = second.astype(int)
    rows = np.arange(len(u))
    v0, v1, v2 = (c[rows, pick] for c in corners)
    normal = cross[rows, pick] / np.maximum(twice[rows, pick], 1e-300)[:, None]
    a, b = u[:, 1], u[:, 2]
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    local = v0 + a[:, None] * (v1 - v0) + b[:, None] * (v2 - v0)
    points = np.einsum("kij,kj->ki", group.linear[inst], local) + group.offset[inst]
    return points, np.einsum("ij,ij->i", points, points) <= radius * radius, normal
