"""Where the pelvis may go: per walking level a 5 cm occupancy grid from the floor height field,
inflated by the body radius, a 10 cm copy for path search, and what is reachable on them.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from .scenes import (
    BODY_RADIUS,
    CEILING,
    FLOOR,
    GRID,
    WALKABLE,
    Flight,
    Level,
    Scene,
    SceneBuilder,
    Seat,
    StepUp,
    TouchSpot,
    heading,
    points_in_boxes,
    surface_height,
)


def _dilate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Binary dilation by a disc (cells)."""
    r = int(np.ceil(radius_cells))
    out = mask.copy()
    padded = np.pad(mask, r)
    n0, n1 = mask.shape
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            if (di == 0 and dj == 0) or di * di + dj * dj > radius_cells * radius_cells:
                continue
            out |= padded[r + di:r + di + n0, r + dj:r + dj + n1]
    return out


def level_grids(scene: Scene, z: float) -> Level:
    n = np.ceil(scene.size / GRID).astype(int)
    cx = (np.arange(n[0]) + 0.5) * GRID
    cy = (np.arange(n[1]) + 0.5) * GRID
    xy = np.stack(np.meshgrid(cx, cy, indexing="ij"), -1)
    walk = scene.boxes[np.isin(scene.kind, WALKABLE)]
    hf = surface_height(walk, xy.reshape(-1, 2), np.full(n[0] * n[1], z + 0.01)).reshape(n)
    blocked = np.abs(hf - z) > 0.01
    body = (z + 0.03, z + 2.0)
    for lo, hi, k in zip(scene.lo, scene.hi, scene.kind):
        if k in (FLOOR, CEILING) or hi[2] <= body[0] or lo[2] >= body[1]:
            continue
        i0, j0 = np.floor(lo[:2] / GRID).astype(int)
        i1, j1 = np.ceil(hi[:2] / GRID).astype(int)
        blocked[max(i0, 0):max(i1, 0), max(j0, 0):max(j1, 0)] = True
    blocked[[0, -1], :] = True
    blocked[:, [0, -1]] = True
    free = ~_dilate(blocked, BODY_RADIUS / GRID)
    m0, m1 = n[0] // 2, n[1] // 2
    coarse = free[:2 * m0, :2 * m1].reshape(m0, 2, m1, 2).all(axis=(1, 3))
    return Level(z=z, free=free, coarse=coarse)


def _component(coarse: np.ndarray, seeds) -> np.ndarray:
    """Cells of the coarse grid connected (4-neighbour) to any seed cell."""
    comp = np.zeros_like(coarse)
    q = deque()
    for s in seeds:
        if coarse[s] and not comp[s]:
            comp[s] = True
            q.append(s)
    n0, n1 = coarse.shape
    while q:
        i, j = q.popleft()
        for a, b2 in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < n0 and 0 <= b2 < n1 and coarse[a, b2] and not comp[a, b2]:
                comp[a, b2] = True
                q.append((a, b2))
    return comp


def keep_reachable_levels(scene: Scene, flights: list[Flight], rng) -> bool:
    """Keep on every level only the cells reachable from the main floor, and only the flights whose
    two landings are; False when the main floor has less than 4 m² of room."""
    # Reachability: the main floor component is the one holding most free space; a platform
    # counts only if its flight's landings are in the components on both ends.
    comps = []
    ground = scene.levels[0].coarse
    seeds = [tuple(np.argwhere(ground)[i]) for i in rng.choice(max(ground.sum(), 1), 8)] if ground.any() else []
    best = None
    for s in seeds:
        c = _component(ground, [s])
        if best is None or c.sum() > best.sum():
            best = c
    if best is None or best.sum() * 0.01 < 4.0:
        return False
    comps.append(best)
    usable_flights = []
    for k in range(1, len(scene.levels)):
        comps.append(np.zeros_like(scene.levels[k].coarse))
    for fl in flights:
        lo_c = scene.coarse_index(fl.landing(False))
        hi_c = scene.coarse_index(fl.landing(True))
        if comps[fl.lower][lo_c] and scene.levels[fl.upper].coarse[hi_c]:
            comps[fl.upper] = _component(scene.levels[fl.upper].coarse, [hi_c])
            usable_flights.append(fl)
    scene.flights = usable_flights
    for k, lv in enumerate(scene.levels):
        lv.coarse = lv.coarse & comps[k]
        fine = np.repeat(np.repeat(lv.coarse, 2, 0), 2, 1)
        lv.free = lv.free & np.pad(fine, ((0, lv.free.shape[0] - fine.shape[0]),
                                          (0, lv.free.shape[1] - fine.shape[1])))
    return True


def reachable_affordances(scene: Scene, b: SceneBuilder) -> tuple[list[TouchSpot], list[Seat], list[StepUp]]:
    """The touch spots, seats and step-ups of the builder that a character standing on a free cell
    can use (wall spots are given the level whose floor is below them)."""
    def reachable(level, xy):
        return 0 <= level < len(scene.levels) and bool(scene.is_free(level, xy))

    boxes = scene.boxes
    touches = []
    for t in b.touches:
        if t.level < 0:                 # a wall spot belongs to the level whose floor is below it
            zf = t.point[2] - 1.6
            t.level = int(np.argmin([abs(lv.z - zf) if lv.z <= t.point[2] - 0.7 else 9.0
                                     for lv in scene.levels]))
        # The hand's way in must be clear: a line from the spot out to where one stands.
        ray = t.point + np.linspace(0.03, 0.55, 12)[:, None] * np.r_[t.side, 0.0] + (
            0.0 if t.vertical else np.array((0, 0, 0.04)))
        if reachable(t.level, t.point[:2] + t.side * (t.inset + 0.55)) and not points_in_boxes(
                ray, boxes).any():
            touches.append(t)
    seats = [s for s in b.seats if reachable(s.level, s.front + heading(s.yaw) * 0.8)]
    steps = [s for s in b.steps if reachable(s.level, s.edge + s.normal * 0.8)]
    return touches, seats, steps
