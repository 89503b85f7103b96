"""Laying out a building: rooms split by walls with door gaps, raised platforms reached by stair
flights, furniture (`furniture.py`), touch spots on the walls; then the walkable levels and what
on them is reachable (`occupancy.py`). `generate_scene(rng)` is the one entry point.
"""
from __future__ import annotations

import numpy as np

from .furniture import furnish
from .occupancy import keep_reachable_levels, level_grids, reachable_affordances
from .scenes import (
    CEILING,
    FLOOR,
    PLATFORM,
    STEP,
    WALKABLE,
    WALL,
    Flight,
    Scene,
    SceneBuilder,
    TouchSpot,
    surface_height,
)


def _walls(b: SceneBuilder):
    """Outer walls, partition walls with door gaps, floor and ceiling slabs."""
    rng, w, d, h = b.rng, b.w, b.d, b.ceiling
    t = rng.uniform(0.1, 0.2)
    b.add((-t, -t, -0.1), (w + t, d + t, 0.0), FLOOR)
    b.add((-t, -t, h), (w + t, d + t, h + 0.1), CEILING)
    door_h = rng.uniform(2.0, min(2.2, h - 0.15))

    def wall_x(x, y0, y1, doors, normals):
        """Wall in the plane x = const (thickness t around x), from y0 to y1, with door gaps."""
        cuts = [y0] + [c for dd in sorted(doors) for c in dd] + [y1]
        for a, c in zip(cuts[::2], cuts[1::2]):
            if c - a > 1e-3:
                b.add((x - t / 2, a, 0), (x + t / 2, c, h), WALL)
                for nx in normals:
                    b.walls.append((x + nx * t / 2, a, x + nx * t / 2, c, np.array((nx, 0.0))))
        for a, c in doors:
            b.add((x - t / 2, a, door_h), (x + t / 2, c, h), WALL)
            b.keepout.append((x - 0.9, a - 0.1, x + 0.9, c + 0.1))

    def wall_y(y, x0, x1, doors, normals):
        cuts = [x0] + [c for dd in sorted(doors) for c in dd] + [x1]
        for a, c in zip(cuts[::2], cuts[1::2]):
            if c - a > 1e-3:
                b.add((a, y - t / 2, 0), (c, y + t / 2, h), WALL)
                for ny in normals:
                    b.walls.append((a, y + ny * t / 2, c, y + ny * t / 2, np.array((0.0, ny))))
        for a, c in doors:
            b.add((a, y - t / 2, door_h), (c, y + t / 2, h), WALL)
            b.keepout.append((a - 0.1, y - 0.9, c + 0.1, y + 0.9))

    def door(length):
        width = rng.uniform(0.95, min(1.4, length - 0.6))
        a = rng.uniform(0.3, length - width - 0.3)
        return a, a + width

    # Rooms: split the building along x into 1-3 rooms of 3-10 m, maybe once more along y.
    n_rooms = 1 if w < 6 else (int(rng.integers(2, 4)) if w >= 9 else int(rng.integers(1, 3)))
    n_rooms = max(n_rooms, int(np.ceil(w / 10)))
    xs = [0.0, w]
    if n_rooms > 1:
        cuts = np.sort(rng.uniform(0, 1, n_rooms - 1))
        free = w - 3.0 * n_rooms
        xs = [0.0] + list(3.0 * np.arange(1, n_rooms) + cuts * free) + [w]
    for x in xs[1:-1]:
        a, c = door(d)
        wall_x(x, 0.0, d, [(a, c)], (-1, 1))
    y_split = None
    if d >= 6.5 and rng.random() < 0.35:
        y_split = rng.uniform(3.0, d - 3.0)
        # Each room crossed gets its own door in the y partition.
        for x0, x1 in zip(xs[:-1], xs[1:]):
            a, c = door(x1 - x0 - t)
            wall_y(y_split, x0 + t / 2, x1 - t / 2, [(x0 + t / 2 + a, x0 + t / 2 + c)], (-1, 1))
    # Outer walls, with 0-2 doors to the outside.
    outer_doors = {side: [] for side in range(4)}
    for _ in range(int(rng.integers(0, 3))):
        side = int(rng.integers(0, 4))
        length = w if side < 2 else d
        if not outer_doors[side]:
            outer_doors[side].append(door(length))
    wall_y(-t / 2, -t, w + t, outer_doors[0], (1,))
    wall_y(d + t / 2, -t, w + t, outer_doors[1], (-1,))
    wall_x(-t / 2, 0.0, d, outer_doors[2], (1,))
    wall_x(w + t / 2, 0.0, d, outer_doors[3], (-1,))
    rooms = []
    ys = [0.0, d] if y_split is None else [0.0, y_split, d]
    for x0, x1 in zip(xs[:-1], xs[1:]):
        for y0, y1 in zip(ys[:-1], ys[1:]):
            rooms.append((x0 + (t / 2 if x0 > 0 else 0), y0 + (t / 2 if y0 > 0 else 0),
                          x1 - (t / 2 if x1 < w else 0), y1 - (t / 2 if y1 < d else 0)))
    return rooms


def _platform(b: SceneBuilder, room, max_height) -> bool:
    """A raised floor along one wall of the room, reached by a perpendicular stair flight."""
    rng = b.rng
    x0, y0, x1, y1 = room
    side = int(rng.integers(0, 4))                 # 0: along y0, 1: along y1, 2: along x0, 3: x1
    along_len = (x1 - x0) if side < 2 else (y1 - y0)
    across_len = (y1 - y0) if side < 2 else (x1 - x0)
    height = rng.uniform(min(0.45, max_height), max_height)
    rise_target = rng.uniform(0.14, 0.19)
    risers = max(2, int(round(height / rise_target)))
    rise = height / risers
    run = rng.uniform(0.26, 0.34)
    # Lower the platform (fewer risers) when the room is too shallow for the flight.
    fit = int(np.floor((across_len - 1.15 - 1.6) / run)) + 1
    if fit < risers:
        if fit < 2:
            return False
        risers, height = fit, fit * rise
    flight_len = (risers - 1) * run
    depth_max = min(3.2, across_len - flight_len - 1.6)
    if depth_max < 1.15:
        return False
    depth = rng.uniform(1.15, depth_max)
    plen = along_len if rng.random() < 0.5 else rng.uniform(min(2.4, along_len), along_len)
    start = 0.0 if rng.random() < 0.5 else along_len - plen
    width = rng.uniform(0.8, min(1.5, plen - 0.2))
    s0 = start + rng.uniform(0.1, plen - width - 0.1)
    # Map (along, across) in the room to world xy for the chosen side.
    def to_xy(a, c):
        if side == 0:
            return np.array((x0 + a, y0 + c))
        if side == 1:
            return np.array((x0 + a, y1 - c))
        if side == 2:
            return np.array((x0 + c, y0 + a))
        return np.array((x1 - c, y0 + a))
    def rect(a0, c0, a1, c1):
        p, q = to_xy(a0, c0), to_xy(a1, c1)
        return np.minimum(p, q), np.maximum(p, q)
    lo, hi = rect(start, 0.0, start + plen, depth)
    if not b.footprint_free(lo[0] + 1e-3, lo[1] + 1e-3, hi[0] - 1e-3, hi[1] - 1e-3, 0.0, height):
        return False
    slo, shi = rect(s0, depth, s0 + width, depth + flight_len + 1.4)
    if not b.footprint_free(slo[0], slo[1], shi[0], shi[1], 0.0, 2.0):
        return False
    b.add((lo[0], lo[1], 0.0), (hi[0], hi[1], height), PLATFORM)
    b.platforms.append((lo[0], lo[1], hi[0], hi[1], height))
    axis = to_xy(0.0, -1.0) - to_xy(0.0, 0.0)      # the flight rises towards the platform
    bottom = to_xy(s0 + width / 2, depth + flight_len)
    for k in range(1, risers):
        a0 = depth + flight_len - k * run
        klo, khi = rect(s0, a0, s0 + width, a0 + run)
        b.add((klo[0], klo[1], 0.0), (khi[0], khi[1], k * rise), STEP)
    b.flights.append(Flight(bottom=bottom, axis=axis, width=width, rise=rise, run=run,
                            risers=risers, z0=0.0, lower=0, upper=len(b.platforms)))
    # Keep the stair foot, its landing and the top landing clear of furniture.
    b.keepout.append(tuple(np.r_[slo, shi]))
    tlo, thi = rect(s0 - 0.3, max(depth - 1.2, 0.0), s0 + width + 0.3, depth)
    b.keepout.append(tuple(np.r_[tlo, thi]))
    if rng.random() < 0.5:                         # a parapet along the open edge
        pt = rng.uniform(0.08, 0.15)
        ph = rng.uniform(0.9, 1.05)
        for a0, a1 in ((start, s0 - 0.05), (s0 + width + 0.05, start + plen)):
            if a1 - a0 > 0.3:
                plo, phi = rect(a0, depth - pt, a1, depth)
                b.add((plo[0], plo[1], height), (phi[0], phi[1], height + ph), WALL)
                u = rng.uniform(0.15, 0.85)
                c = plo + (phi - plo) * np.where(np.abs(axis) > 0.5, 0.5, u)
                b.touches.append(TouchSpot(np.array((*c, height + ph)), np.array((0, 0, 1.0)),
                                           axis.copy(), pt / 2, len(b.platforms)))
    return True


def _wall_touches(b: SceneBuilder, z_of, n_per_m=0.4):
    rng = b.rng
    for x0, y0, x1, y1, n in b.walls:
        length = max(x1 - x0, y1 - y0)
        for _ in range(rng.poisson(length * n_per_m)):
            u = rng.uniform(0.4, length - 0.4) if length > 0.8 else None
            if u is None:
                continue
            p = np.array((x0, y0)) + (np.array((x1 - x0, y1 - y0)) / length) * u
            zf = z_of(p + n * 0.5)
            b.touches.append(TouchSpot(np.array((*p, zf + rng.uniform(0.8, 1.6))), np.array((*n, 0.0)),
                                       n, 0.0, -1))


def generate_scene(rng: np.random.Generator, scene_id: str = "scene") -> Scene:
    """A random furnished building, laid out again until it has something reachable to sit on,
    to step onto and to touch, and (all but a few) a usable stair flight."""
    fallback = None
    for attempt in range(30):
        scene = _try_scene(rng, scene_id)
        if scene is None:
            continue
        if scene.flights or attempt >= 12:
            return scene
        fallback = fallback or scene
    if fallback is not None:
        return fallback
    raise RuntimeError("could not lay out a usable scene in 30 tries")   # never seen in practice


def _try_scene(rng, scene_id):
    """One layout: None when its floor or its affordances are out of reach."""
    b = _build(rng)
    scene = Scene(scene_id=scene_id, size=np.array((b.w, b.d)), ceiling=b.ceiling,
                  lo=np.array(b.lo), hi=np.array(b.hi), kind=np.array(b.kind))
    walk = scene.boxes[np.isin(scene.kind, WALKABLE)]
    _wall_touches(b, lambda p: float(surface_height(walk, np.clip(p, 0, scene.size), 5.0)))
    zs = [0.0] + [p[4] for p in b.platforms]
    scene.levels = [level_grids(scene, z) for z in zs]
    if not keep_reachable_levels(scene, b.flights, rng):
        return None
    scene.touches, scene.seats, scene.steps = reachable_affordances(scene, b)
    if not (scene.touches and scene.seats and scene.steps):
        return None
    return scene


def _build(rng) -> SceneBuilder:
    """Walls and rooms, platforms with their stairs, and the furniture of every room and platform."""
    # Sizes skewed small (most homes and offices are): the full range still comes up.
    w, d = 3.5 + 8.5 * rng.random() ** 1.5, 3.0 + 7.0 * rng.random() ** 1.5
    ceiling = rng.uniform(2.5, 3.4)
    b = SceneBuilder(rng, w, d, ceiling)
    rooms = _walls(b)
    _add_platforms(b, rooms, max_height=min(1.3, ceiling - 2.15))
    for room in rooms:
        furnish(b, room, 0.0, 0)
    for k, (x0, y0, x1, y1, z) in enumerate(b.platforms):
        inner = (x0 + 0.05, y0 + 0.05, x1 - 0.05, y1 - 0.05)
        furnish(b, inner, z, k + 1, area_scale=0.7)
    return b


def _add_platforms(b: SceneBuilder, rooms, max_height: float) -> None:
    """Most scenes have a platform (some two) with stairs, headroom kept above it."""
    rng = b.rng
    if not (max_height > 0.35 and rng.random() < 0.95):
        return
    order = rng.permutation(len(rooms))
    want = 2 if rng.random() < 0.3 else 1
    n_platforms = 0
    for r in list(order) * 2:
        for _ in range(5):
            if _platform(b, rooms[r], max_height):
                n_platforms += 1
                break
        if n_platforms >= want:
            break
