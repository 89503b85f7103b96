"""Procedural indoor scenes: rooms, levels joined by stairs, furniture, and what each thing affords.

A scene is a union of axis-aligned solid boxes (walls, floor and ceiling slabs, platforms, stair
steps, furniture parts), plus affordance records the behaviours use: seats, surfaces to touch,
boxes to step onto, stair flights. Per walking level there is a 5 cm occupancy grid of where the
pelvis may go (inflated by the body radius) and a 10 cm copy for path search.

World frame: Z up, metres; the building interior spans [0, W] x [0, D], floor at z = 0.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

# Solid kinds (the sequence files store them, so the values are part of the format).
FLOOR, CEILING, WALL, PLATFORM, STEP, FURNITURE, STEP_BOX, CLUTTER = range(8)
KIND_NAMES = ("floor", "ceiling", "wall", "platform", "step", "furniture", "step_box", "clutter")
WALKABLE = (FLOOR, PLATFORM, STEP, STEP_BOX)

GRID = 0.05                 # occupancy / height-field cell (m)
BODY_RADIUS = 0.30          # how far the pelvis path keeps from obstacles (arms swing at ~0.25)
LANDING = 0.45              # stair landing points: this far off the first/last riser


@dataclass
class Flight:
    """A straight stair flight. `bottom` is the centre of the first riser's foot."""
    bottom: np.ndarray          # [2] xy
    axis: np.ndarray            # [2] unit, pointing up the flight
    width: float
    rise: float
    run: float
    risers: int                 # treads = risers - 1; the last riser ends at the upper level
    z0: float                   # lower level height
    lower: int                  # level indices
    upper: int

    @property
    def z1(self) -> float:
        return self.z0 + self.risers * self.rise

    @property
    def length(self) -> float:
        return (self.risers - 1) * self.run

    def along(self, xy):
        """Distance of xy [..., 2] from the first riser along the axis."""
        return (np.asarray(xy) - self.bottom) @ self.axis

    def landing(self, upper: bool) -> np.ndarray:
        return self.bottom + self.axis * ((self.length + LANDING) if upper else -LANDING)


@dataclass
class Seat:
    front: np.ndarray           # [2] centre of the seat's front edge
    yaw: float                  # direction a sitter faces
    height: float               # seat surface z
    depth: float                # front edge to backrest (or to the back of the seat)
    backrest: bool
    level: int


@dataclass
class TouchSpot:
    point: np.ndarray           # [3] on the surface
    normal: np.ndarray          # [3] out of the surface: horizontal (a wall face) or +z (a top)
    side: np.ndarray            # [2] unit, from the spot towards where one stands
    inset: float                # horizontal distance from the spot to the surface's edge on that side
    level: int                  # -1 until known

    @property
    def vertical(self) -> bool:
        return abs(self.normal[2]) < 0.5


@dataclass
class StepUp:
    box: int                    # solid index
    edge: np.ndarray            # [2] centre of the approached edge
    normal: np.ndarray          # [2] out of the approached face
    depth: float                # box size along -normal
    width: float
    top: float
    level: int


@dataclass
class Level:
    z: float
    free: np.ndarray            # [nx, ny] bool, 5 cm: pelvis may be here
    coarse: np.ndarray          # [nx/2, ny/2] bool, 10 cm: all four fine cells free


@dataclass
class Scene:
    scene_id: str
    size: np.ndarray            # [2] interior W, D
    ceiling: float
    lo: np.ndarray              # [K, 3] solid boxes
    hi: np.ndarray              # [K, 3]
    kind: np.ndarray            # [K] int
    levels: list[Level] = field(default_factory=list)
    flights: list[Flight] = field(default_factory=list)
    seats: list[Seat] = field(default_factory=list)
    touches: list[TouchSpot] = field(default_factory=list)
    steps: list[StepUp] = field(default_factory=list)

    @property
    def boxes(self) -> np.ndarray:
        """[K, 6] (xmin, ymin, zmin, xmax, ymax, zmax)."""
        return np.concatenate([self.lo, self.hi], 1)

    def surface_height(self, xy, below=None) -> np.ndarray:
        """Height of the walkable surface under xy [..., 2]: the highest walkable top not above
        `below` [...] (+ 5 cm), or at any height when `below` is None."""
        return surface_height(self.boxes[np.isin(self.kind, WALKABLE)], xy, below)

    def grid_index(self, xy, res=GRID):
        ij = np.floor(np.asarray(xy) / res).astype(int)
        n = np.ceil(self.size / res).astype(int)
        return np.clip(ij, 0, n - 1)

    def coarse_index(self, xy) -> tuple[int, int]:
        n = self.levels[0].coarse.shape
        ij = np.floor(np.asarray(xy) / (2 * GRID)).astype(int)
        return int(np.clip(ij[0], 0, n[0] - 1)), int(np.clip(ij[1], 0, n[1] - 1))

    def is_free(self, level: int, xy) -> np.ndarray:
        ij = self.grid_index(xy)
        return self.levels[level].free[ij[..., 0], ij[..., 1]]

    def level_at(self, xyz) -> int:
        """The level whose height is nearest the floor under a standing point [3]."""
        z = float(self.surface_height(np.asarray(xyz)[:2], np.asarray(xyz)[2]))
        return int(np.argmin([abs(lv.z - z) for lv in self.levels]))


def surface_height(boxes, xy, below=None):
    """Highest top of `boxes` [K, 6] containing xy [..., 2] (0 where none), optionally only tops
    at most 5 cm above `below` [...]."""
    xy = np.asarray(xy, float)
    inside = ((xy[..., None, 0] >= boxes[:, 0]) & (xy[..., None, 0] <= boxes[:, 3])
              & (xy[..., None, 1] >= boxes[:, 1]) & (xy[..., None, 1] <= boxes[:, 4]))
    top = np.broadcast_to(boxes[:, 5], inside.shape)
    if below is not None:
        inside &= top <= np.asarray(below, float)[..., None] + 0.05
    return np.where(inside, top, 0.0).max(-1, initial=0.0)


def points_in_boxes(p, boxes, margin=0.0) -> np.ndarray:
    """[...] bool: is p [..., 3] strictly inside any box [K, 6] shrunk by `margin`?"""
    p = np.asarray(p)
    lo, hi = boxes[:, :3] + margin, boxes[:, 3:] - margin
    return np.any(np.all((p[..., None, :] > lo) & (p[..., None, :] < hi), -1), -1)


# ----------------------------------------------------------------------------------------------
# Layout


class _Builder:
    def __init__(self, rng: np.random.Generator, w: float, d: float, ceiling: float):
        self.rng, self.w, self.d, self.ceiling = rng, w, d, ceiling
        self.lo, self.hi, self.kind = [], [], []
        self.keepout = []                # xy rectangles furniture must leave free (doors, stairs)
        self.seats, self.touches, self.steps, self.flights = [], [], [], []
        self.platforms = []              # (x0, y0, x1, y1, z) walkable tops above the floor
        self.walls = []                  # (x0, y0, x1, y1, normal(2)) inner wall faces, for touching

    def add(self, lo, hi, kind) -> int:
        self.lo.append(np.array(lo, float))
        self.hi.append(np.array(hi, float))
        self.kind.append(kind)
        return len(self.kind) - 1

    def footprint_free(self, x0, y0, x1, y1, zlo, zhi, gap=0.0) -> bool:
        """No solid (other than floor/ceiling) overlaps the box grown by `gap` horizontally, and it
        stays clear of keep-out zones."""
        if x0 < 0 or y0 < 0 or x1 > self.w or y1 > self.d:
            return False
        for k, lo, hi in zip(self.kind, self.lo, self.hi):
            if k in (FLOOR, CEILING):
                continue
            if (x0 - gap < hi[0] and x1 + gap > lo[0] and y0 - gap < hi[1] and y1 + gap > lo[1]
                    and zlo < hi[2] and zhi > lo[2]):
                return False
        for kx0, ky0, kx1, ky1 in self.keepout:
            if x0 < kx1 and x1 > kx0 and y0 < ky1 and y1 > ky0:
                return False
        return True


def _rect(cx, cy, sx, sy):
    return cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2


def _walls(b: _Builder):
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


def _platform(b: _Builder, room, max_height) -> bool:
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


def _oriented(yaw_index, w, d):
    """Footprint size and facing for an item of width w (across) and depth d facing yaw_index*90°."""
    yaw = yaw_index * np.pi / 2
    face = np.array((np.cos(yaw), np.sin(yaw))).round()
    size = np.array((d, w)) if yaw_index % 2 == 0 else np.array((w, d))
    return size, face, yaw


def _place(b: _Builder, region, size, z0, zhi, gap, against_wall_face=None, tries=30):
    """A random free centre for a footprint of `size` in region (x0, y0, x1, y1), or None.
    With `against_wall_face` (unit 2-vector), the footprint's back touches a wall on that side."""
    rng = b.rng
    x0, y0, x1, y1 = region
    if x1 - x0 < size[0] or y1 - y0 < size[1]:
        return None
    for _ in range(tries):
        if against_wall_face is None:
            c = np.array((rng.uniform(x0 + size[0] / 2, x1 - size[0] / 2),
                          rng.uniform(y0 + size[1] / 2, y1 - size[1] / 2)))
        else:
            n = against_wall_face
            c = np.array((rng.uniform(x0 + size[0] / 2, x1 - size[0] / 2),
                          rng.uniform(y0 + size[1] / 2, y1 - size[1] / 2)))
            if n[0] > 0.5:
                c[0] = x0 + size[0] / 2
            elif n[0] < -0.5:
                c[0] = x1 - size[0] / 2
            elif n[1] > 0.5:
                c[1] = y0 + size[1] / 2
            else:
                c[1] = y1 - size[1] / 2
        r = _rect(c[0], c[1], size[0], size[1])
        if b.footprint_free(*r, z0, zhi, gap):
            return c
    return None


def _legs(b, c, size, z0, top, leg, kind=FURNITURE):
    for sx in (-1, 1):
        for sy in (-1, 1):
            lc = c + np.array((sx * (size[0] / 2 - leg / 2), sy * (size[1] / 2 - leg / 2)))
            b.add((lc[0] - leg / 2, lc[1] - leg / 2, z0), (lc[0] + leg / 2, lc[1] + leg / 2, top), kind)


def _seat_item(b: _Builder, region, z0, level, kind):
    """Chair, stool, bench, sofa or bed; records its seat spots."""
    rng = b.rng
    wall_face = None
    if kind == "chair":
        w, d, h = rng.uniform(0.42, 0.56), rng.uniform(0.42, 0.55), rng.uniform(0.40, 0.52)
        back = rng.random() < 0.85
    elif kind == "stool":
        w = d = rng.uniform(0.32, 0.42)
        h, back = rng.uniform(0.45, 0.66), False
    elif kind == "bench":
        w, d, h, back = rng.uniform(1.0, 1.8), rng.uniform(0.35, 0.45), rng.uniform(0.40, 0.48), False
    elif kind == "sofa":
        w, d, h, back = rng.uniform(1.4, 2.4), rng.uniform(0.8, 1.0), rng.uniform(0.36, 0.46), True
    else:                                          # bed: sat on from its long side
        w, d, h, back = rng.uniform(1.9, 2.1), rng.uniform(0.9, 1.8), rng.uniform(0.40, 0.60), False
    yi = int(rng.integers(0, 4))
    size, face, yaw = _oriented(yi, w, d)
    back_t = rng.uniform(0.12, 0.22) if kind == "sofa" else rng.uniform(0.03, 0.06)
    back_h = rng.uniform(0.35, 0.55)
    top = z0 + h + (back_h if back else 0.0)
    if kind in ("sofa", "bed"):
        wall_face = face if kind == "sofa" else np.array((-face[1], face[0]))
    c = _place(b, region, size, z0, z0 + 2.0, 0.25, against_wall_face=wall_face)
    if c is None:
        return
    # Room in front of a seat for standing up: the sitter's feet go there.
    front = c + face * (size @ np.abs(face)) / 2
    free_front = _rect(*(front + face * 0.45), *(np.abs(face) * 0.9 + np.abs(face[::-1]) * min(w, 1.0)))
    if not b.footprint_free(*free_front, z0, z0 + 2.0, 0.0):
        return
    lo2, hi2 = c - size / 2, c + size / 2
    thick = rng.uniform(0.04, 0.07)
    if kind in ("sofa", "bed"):
        b.add((lo2[0], lo2[1], z0), (hi2[0], hi2[1], z0 + h), FURNITURE)
    else:
        b.add((lo2[0], lo2[1], z0 + h - thick), (hi2[0], hi2[1], z0 + h), FURNITURE)
        _legs(b, c, size, z0, z0 + h - thick, rng.uniform(0.03, 0.05))
    depth = d
    arms = 0.0
    if back:
        # Backrest across the rear edge.
        rear = c - face * (size @ np.abs(face)) / 2
        blo = np.minimum(rear, rear + face * back_t) - np.abs(face[::-1]) * w / 2
        bhi = np.maximum(rear, rear + face * back_t) + np.abs(face[::-1]) * w / 2
        b.add((blo[0], blo[1], z0 + h), (bhi[0], bhi[1], z0 + h + back_h), FURNITURE)
        depth = d - back_t
        if kind == "sofa" and rng.random() < 0.7:
            arms = rng.uniform(0.1, 0.2)
            ah = rng.uniform(0.15, 0.25)
            side = np.abs(face[::-1])
            for s in (-1, 1):
                edge = c + side * s * (w / 2 - arms / 2)
                alo = edge - (np.abs(face) * size + side * arms) / 2
                ahi = edge + (np.abs(face) * size + side * arms) / 2
                b.add((alo[0], alo[1], z0 + h), (ahi[0], ahi[1], z0 + h + ah), FURNITURE)
        # The top of a backrest is leant on from behind (unless it stands against a wall).
        b.touches.append(TouchSpot(np.array((*(rear + face * back_t * 0.5), z0 + h + back_h)),
                                   np.array((0, 0, 1.0)), -face, back_t * 0.5, level))
    # Seat spots along the front edge, away from the arms.
    usable = w - 2 * arms - 0.5
    n_spots = 1 if usable < 0.6 else min(3, int(usable / 0.6) + 1)
    lateral = np.array((-face[1], face[0]))
    for k in range(n_spots):
        u = 0.0 if n_spots == 1 else (k / (n_spots - 1) - 0.5) * usable
        b.seats.append(Seat(front=front + lateral * u, yaw=float(yaw), height=z0 + h,
                            depth=float(depth), backrest=bool(back), level=level))


def _table(b: _Builder, region, z0, level):
    rng = b.rng
    coffee = rng.random() < 0.3
    w, d = (rng.uniform(0.8, 1.2), rng.uniform(0.5, 0.7)) if coffee else (
        rng.uniform(0.9, 1.8), rng.uniform(0.6, 1.0))
    h = rng.uniform(0.38, 0.5) if coffee else rng.uniform(0.70, 0.79)
    size, face, _ = _oriented(int(rng.integers(0, 2)), w, d)
    c = _place(b, region, size, z0, z0 + 2.0, 0.6)
    if c is None:
        return
    thick = rng.uniform(0.03, 0.05)
    lo2, hi2 = c - size / 2, c + size / 2
    b.add((lo2[0], lo2[1], z0 + h - thick), (hi2[0], hi2[1], z0 + h), FURNITURE)
    _legs(b, c, size, z0, z0 + h - thick, rng.uniform(0.04, 0.07))
    # Clutter on the table; touch spots on the free parts of the top near each long edge.
    items = []
    for _ in range(int(rng.integers(0, 3))):
        s = rng.uniform(0.08, 0.3, 2)
        p = c + (rng.uniform(-0.5, 0.5, 2) * (size - s - 0.1))
        if all(np.any(np.abs(p - q) > (s + t) / 2 + 0.05) for q, t in items):
            items.append((p, s))
            b.add((p[0] - s[0] / 2, p[1] - s[1] / 2, z0 + h),
                  (p[0] + s[0] / 2, p[1] + s[1] / 2, z0 + h + rng.uniform(0.03, 0.3)), CLUTTER)
    if coffee:
        return
    for axis in range(2):
        for sgn in (-1, 1):
            n = np.zeros(2)
            n[axis] = sgn
            for _ in range(2):
                inset = rng.uniform(0.12, 0.3)
                p = c.copy()
                p[axis] += sgn * (size[axis] / 2 - inset)
                p[1 - axis] += rng.uniform(-0.35, 0.35) * size[1 - axis]
                if all(np.any(np.abs(p - q) > t2 / 2 + 0.12) for q, t2 in items):
                    b.touches.append(TouchSpot(np.array((p[0], p[1], z0 + h)),
                                               np.array((0, 0, 1.0)), n, inset, level))


def _cabinet(b: _Builder, region, z0, level):
    rng = b.rng
    w, d, h = rng.uniform(0.4, 1.6), rng.uniform(0.3, 0.6), rng.uniform(0.8, 2.1)
    yi = int(rng.integers(0, 4))
    size, face, _ = _oriented(yi, w, d)
    c = _place(b, region, size, z0, z0 + 2.0, 0.05, against_wall_face=face)
    if c is None:
        return
    lo2, hi2 = c - size / 2, c + size / 2
    b.add((lo2[0], lo2[1], z0), (hi2[0], hi2[1], z0 + h), FURNITURE)
    front = c + face * (size @ np.abs(face)) / 2
    lateral = np.array((-face[1], face[0]))
    zt = z0 + rng.uniform(0.8, min(1.5, h - 0.1)) if h > 0.95 else None
    if zt is not None:
        b.touches.append(TouchSpot(np.array((*(front + lateral * rng.uniform(-0.3, 0.3) * w), zt)),
                                   np.array((*face, 0.0)), face, 0.0, level))
    if h < 1.25:
        inset = min(0.15, d / 2)
        b.touches.append(TouchSpot(np.array((*(front - face * inset), z0 + h)), np.array((0, 0, 1.0)),
                                   face, inset, level))


def _step_box(b: _Builder, region, z0, level):
    rng = b.rng
    size = rng.uniform(0.6, 1.0, 2)
    h = rng.uniform(0.12, 0.35)
    c = _place(b, region, size, z0, z0 + 2.0, 0.45)
    if c is None:
        return
    i = b.add((c[0] - size[0] / 2, c[1] - size[1] / 2, z0), (c[0] + size[0] / 2, c[1] + size[1] / 2, z0 + h),
              STEP_BOX)
    for axis in range(2):
        for s in (-1, 1):
            n = np.zeros(2)
            n[axis] = s
            b.steps.append(StepUp(box=i, edge=c + n * size[axis] / 2, normal=n, depth=float(size[axis]),
                                  width=float(size[1 - axis]), top=z0 + h, level=level))


def _clutter(b: _Builder, region, z0):
    rng = b.rng
    s = rng.uniform(0.1, 0.5, 2)
    h = rng.uniform(0.05, 0.5)
    wall = rng.random() < 0.6
    face = np.array([(1, 0), (-1, 0), (0, 1), (0, -1)][int(rng.integers(0, 4))], float)
    c = _place(b, region, s, z0, z0 + 2.0, 0.05 if wall else 0.4, against_wall_face=face if wall else None)
    if c is not None:
        b.add((c[0] - s[0] / 2, c[1] - s[1] / 2, z0), (c[0] + s[0] / 2, c[1] + s[1] / 2, z0 + h), CLUTTER)


def _furnish(b: _Builder, region, z0, level, area_scale=1.0):
    rng = b.rng
    area = (region[2] - region[0]) * (region[3] - region[1])
    n = max(1, int(round(area / rng.uniform(2.5, 5.0) * area_scale)))
    kinds = rng.choice(["chair", "stool", "bench", "sofa", "bed", "table", "cabinet", "step_box",
                        "clutter"], size=n,
                       p=[0.2, 0.07, 0.06, 0.1, 0.06, 0.15, 0.12, 0.1, 0.14])
    # Every room has something to sit on and something to step onto, more often than not.
    seats = ["chair"] * (1 + rng.poisson(area / 12.0)) + (["sofa"] if rng.random() < 0.3 else [])
    kinds = seats + (
        ["step_box"] if rng.random() < 0.85 else []) + list(kinds)
    for k in kinds:
        if k in ("chair", "stool", "bench", "sofa", "bed"):
            _seat_item(b, region, z0, level, k)
        elif k == "table":
            _table(b, region, z0, level)
        elif k == "cabinet":
            _cabinet(b, region, z0, level)
        elif k == "step_box":
            _step_box(b, region, z0, level)
        else:
            _clutter(b, region, z0)


def _wall_touches(b: _Builder, z_of, n_per_m=0.4):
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


# ----------------------------------------------------------------------------------------------
# Grids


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


def _level_grids(scene: Scene, z: float) -> Level:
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


# ----------------------------------------------------------------------------------------------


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
    # Sizes skewed small (most homes and offices are): the full range still comes up.
    w, d = 3.5 + 8.5 * rng.random() ** 1.5, 3.0 + 7.0 * rng.random() ** 1.5
    ceiling = rng.uniform(2.5, 3.4)
    b = _Builder(rng, w, d, ceiling)
    rooms = _walls(b)
    # Levels: most scenes have a platform (some two) with stairs, headroom kept above it.
    max_h = min(1.3, ceiling - 2.15)
    n_platforms = 0
    if max_h > 0.35 and rng.random() < 0.95:
        order = rng.permutation(len(rooms))
        want = 2 if rng.random() < 0.3 else 1
        for r in list(order) * 2:
            for _ in range(5):
                if _platform(b, rooms[r], max_h):
                    n_platforms += 1
                    break
            if n_platforms >= want:
                break
    for room in rooms:
        _furnish(b, room, 0.0, 0)
    for k, (x0, y0, x1, y1, z) in enumerate(b.platforms):
        inner = (x0 + 0.05, y0 + 0.05, x1 - 0.05, y1 - 0.05)
        _furnish(b, inner, z, k + 1, area_scale=0.7)
    scene = Scene(scene_id=scene_id, size=np.array((w, d)), ceiling=ceiling,
                  lo=np.array(b.lo), hi=np.array(b.hi), kind=np.array(b.kind))
    walk = scene.boxes[np.isin(scene.kind, WALKABLE)]
    _wall_touches(b, lambda p: float(surface_height(walk, np.clip(p, 0, scene.size), 5.0)))
    zs = [0.0] + [p[4] for p in b.platforms]
    scene.levels = [_level_grids(scene, z) for z in zs]
    scene.flights = b.flights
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
        return None
    comps.append(best)
    usable_flights = []
    for k in range(1, len(scene.levels)):
        comps.append(np.zeros_like(scene.levels[k].coarse))
    for fl in b.flights:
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
    scene.touches = touches
    scene.seats = [s for s in b.seats if reachable(s.level, s.front + _dir(s.yaw) * 0.8)]
    scene.steps = [s for s in b.steps if reachable(s.level, s.edge + s.normal * 0.8)]
    if not (scene.touches and scene.seats and scene.steps):
        return None
    return scene


def _dir(yaw):
    return np.array((np.cos(yaw), np.sin(yaw)))
