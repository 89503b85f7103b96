"""A scene as data: solid boxes, what each thing affords, and the walkable levels.

A scene is a union of axis-aligned solid boxes (walls, floor and ceiling slabs, platforms, stair
steps, furniture parts), plus affordance records the behaviours use: seats, surfaces to touch,
boxes to step onto, stair flights. Per walking level there is a 5 cm occupancy grid of where the
pelvis may go (inflated by the body radius) and a 10 cm copy for path search (`occupancy.py`).
`layout.generate_scene` makes one; `SceneBuilder` collects its parts while it is laid out.

World frame: Z up, metres; the building interior spans [0, W] x [0, D], floor at z = 0.
"""
from __future__ import annotations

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


class SceneBuilder:
    """The boxes and affordances of a scene being laid out (`layout.py`, `furniture.py`)."""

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


def centred_rect(cx, cy, sx, sy):
    """(x0, y0, x1, y1) of a size (sx, sy) rectangle centred on (cx, cy)."""
    return cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2


def heading(yaw) -> np.ndarray:
    """[2] unit vector of a yaw (radians, about +z)."""
    return np.array((np.cos(yaw), np.sin(yaw)))
