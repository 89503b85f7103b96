"""Area-weighted points on triangles inside a sphere (numpy only, no bpy).

The scene sampler feeds triangles object by object (in chunks), world space. For each chunk it keeps
at most `count` accepted points and the chunk's estimated area inside the sphere; `points()` merges
the chunks by area. Memory is bounded by one chunk plus `count` points per chunk, whatever the scene.

Each triangle that may touch the sphere is sampled through the smaller of two regions that contain
its part inside the sphere: the triangle itself, or the disc where its plane cuts the sphere (a floor
of two huge triangles is sampled in that disc, not over its whole area). Points outside the triangle
or the sphere are rejected; sampling each region in proportion to its area keeps the accepted points
uniform per unit of surface area.
"""
from __future__ import annotations

import numpy as np

CHUNK_TRIANGLES = 1 << 18


class SphereSurfaceSampler:
    """Collects uniform surface samples within `radius` of `center` (world space)."""

    def __init__(self, center, radius: float, count: int, rng: np.random.Generator,
                 max_rounds: int = 12):
        self.center = np.asarray(center, np.float64).reshape(3)
        self.radius = float(radius)
        self.count = int(count)
        self.rng = rng
        self.max_rounds = max_rounds
        self._chunks: list[tuple[np.ndarray, float]] = []   # (points [k, 3], area inside the sphere)

    def add_mesh(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        """vertices [V, 3] (world space), triangles [F, 3] vertex indices."""
        for s in range(0, len(triangles), CHUNK_TRIANGLES):
            tri = triangles[s:s + CHUNK_TRIANGLES]
            self._add_chunk(vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]])

    def add_corners(self, v0: np.ndarray, v1: np.ndarray, v2: np.ndarray) -> None:
        """Triangles given by their corners [F, 3] each (world space)."""
        for s in range(0, len(v0), CHUNK_TRIANGLES):
            self._add_chunk(v0[s:s + CHUNK_TRIANGLES], v1[s:s + CHUNK_TRIANGLES], v2[s:s + CHUNK_TRIANGLES])

    def add_points(self, points: np.ndarray, area: float) -> None:
        """Points [K, 3] already drawn uniformly on surfaces of `area` inside the sphere."""
        if len(points) and area > 0:
            self._chunks.append((np.asarray(points, np.float64)[: self.count], float(area)))

    def _add_chunk(self, v0, v1, v2) -> None:
        c, r = self.center, self.radius
        lo = np.minimum(np.minimum(v0, v1), v2)
        hi = np.maximum(np.maximum(v0, v1), v2)
        gap = np.maximum(lo - c, 0) + np.maximum(c - hi, 0)
        near = np.einsum("ij,ij->i", gap, gap) <= r * r
        if not near.any():
            return
        v0 = v0[near].astype(np.float64)
        v1 = v1[near].astype(np.float64)
        v2 = v2[near].astype(np.float64)
        e1, e2 = v1 - v0, v2 - v0
        n = np.cross(e1, e2)
        twice_area = np.linalg.norm(n, axis=1)
        ok = twice_area > 0
        v0, e1, e2, n, twice_area = v0[ok], e1[ok], e2[ok], n[ok], twice_area[ok]
        if not len(v0):
            return
        unit_n = n / twice_area[:, None]
        plane_dist = np.einsum("ij,ij->i", c - v0, unit_n)
        disc_r2 = r * r - plane_dist ** 2
        keep = disc_r2 > 0
        v0, e1, e2, unit_n, plane_dist, disc_r2, twice_area = (
            a[keep] for a in (v0, e1, e2, unit_n, plane_dist, disc_r2, twice_area))
        tri_area = 0.5 * twice_area
        if not len(v0):
            return
        disc_area = np.pi * disc_r2
        use_disc = disc_area < tri_area
        region = np.where(use_disc, disc_area, tri_area)
        total = float(region.sum())
        cdf = np.cumsum(region) / total
        disc_centre = c - plane_dist[:, None] * unit_n
        # An orthonormal basis of each triangle's plane, for sampling its disc.
        ax_u = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
        ax_v = np.cross(unit_n, ax_u)

        accepted, tried, kept = [], 0, 0
        per_round = max(self.count, 256)
        for _ in range(self.max_rounds):
            pick = np.minimum(np.searchsorted(cdf, self.rng.random(per_round), side="right"), len(cdf) - 1)
            a, b = self.rng.random(per_round), self.rng.random(per_round)
            # Uniform in the triangle: reflect (a, b) into the lower half of the unit square.
            flip = a + b > 1
            ta, tb = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
            p_tri = v0[pick] + ta[:, None] * e1[pick] + tb[:, None] * e2[pick]
            # Uniform in the disc.
            rad = np.sqrt(disc_r2[pick] * a)
            ang = 2 * np.pi * b
            p_disc = (disc_centre[pick] + (rad * np.cos(ang))[:, None] * ax_u[pick]
                      + (rad * np.sin(ang))[:, None] * ax_v[pick])
            d = use_disc[pick]
            p = np.where(d[:, None], p_disc, p_tri)
            inside = np.einsum("ij,ij->i", p - c, p - c) <= r * r
            inside &= ~d | _in_triangle(p, v0[pick], e1[pick], e2[pick])
            tried += per_round
            got = p[inside]
            accepted.append(got)
            kept += len(got)
            if kept >= self.count:
                break
        pts = np.concatenate(accepted)[: self.count] if accepted else np.zeros((0, 3))
        area = total * (sum(len(x) for x in accepted) / tried)
        if len(pts) and area > 0:
            self._chunks.append((pts, area))

    @property
    def area(self) -> float:
        """Estimated surface area inside the sphere, over everything added."""
        return float(sum(a for _, a in self._chunks))

    def points(self) -> np.ndarray:
        """`count` points [N, 3] (float32), spread over the chunks by area; [0, 3] when nothing was near."""
        if not self._chunks:
            return np.zeros((0, 3), np.float32)
        areas = np.array([a for _, a in self._chunks])
        counts = self.rng.multinomial(self.count, areas / areas.sum())
        out = []
        for (pts, _), k in zip(self._chunks, counts):
            if k == 0:
                continue
            if k <= len(pts):
                out.append(pts[:k])
            else:                                   # a chunk that ran out of rounds: reuse its points
                out.append(pts[self.rng.integers(0, len(pts), size=k)])
        points = np.concatenate(out)
        self.rng.shuffle(points)
        return points.astype(np.float32)


def _in_triangle(p, v0, e1, e2) -> np.ndarray:
    """Whether points p [K, 3] in the planes of triangles (v0, e1, e2) lie inside them."""
    w = p - v0
    d11 = np.einsum("ij,ij->i", e1, e1)
    d12 = np.einsum("ij,ij->i", e1, e2)
    d22 = np.einsum("ij,ij->i", e2, e2)
    dw1 = np.einsum("ij,ij->i", w, e1)
    dw2 = np.einsum("ij,ij->i", w, e2)
    den = d11 * d22 - d12 * d12
    s = (d22 * dw1 - d12 * dw2) / den
    t = (d11 * dw2 - d12 * dw1) / den
    eps = 1e-9
    return (s >= -eps) & (t >= -eps) & (s + t <= 1 + eps)
