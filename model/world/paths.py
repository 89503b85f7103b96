"""Walking routes: A* on the occupancy grid, smoothed into a curve, and a speed profile in time.

A route is a polyline resampled every 2 cm (world xy, metres) with its heading and curvature, plus
the arc-length intervals that climb or descend a stair flight. The speed profile bounds
acceleration, slows in turns (lateral acceleration bound) and on stairs, and starts and stops at
rest; `timing` turns it into an arc length per 30 fps frame.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from .scenes import GRID, LANDING, Flight, Scene

DS = 0.02                    # route resampling step (m)
MIN_ROUTE = 0.1              # shorter routes are not walked (turn in place instead)
FPS = 30.0


@dataclass
class Route:
    xy: np.ndarray                        # [N, 2] every DS metres
    heading: np.ndarray                   # [N] tangent direction (unwrapped)
    curvature: np.ndarray                 # [N] 1/m
    stairs: list = field(default_factory=list)   # (s0, s1, flight, going_up)

    @property
    def length(self) -> float:
        return DS * (len(self.xy) - 1)


def astar(free: np.ndarray, start, goal, penalty: np.ndarray | None = None):
    """8-connected A* on a bool grid; returns the cell path [(i, j), ...] or None.
    `penalty` [n0, n1] adds a cost for entering a cell (keeps paths off walls)."""
    n0, n1 = free.shape
    start, goal = tuple(map(int, start)), tuple(map(int, goal))
    if not (free[start] and free[goal]):
        return None
    steps = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0), (1, 1, math.sqrt(2)),
             (1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)), (-1, -1, math.sqrt(2))]
    pen = penalty if penalty is not None else np.zeros(free.shape)
    freel, penl = free.tolist(), pen.tolist()
    gi, gj = goal

    def h(i, j):
        di, dj = abs(i - gi), abs(j - gj)
        return max(di, dj) + (math.sqrt(2) - 1) * min(di, dj)

    best = {start: 0.0}
    parent = {start: None}
    heap = [(h(*start), 0.0, start)]
    while heap:
        _, g, cur = heapq.heappop(heap)
        if cur == goal:
            path = []
            while cur is not None:
                path.append(cur)
                cur = parent[cur]
            return path[::-1]
        if g > best.get(cur, math.inf):
            continue
        i, j = cur
        for di, dj, c in steps:
            a, b = i + di, j + dj
            if not (0 <= a < n0 and 0 <= b < n1) or not freel[a][b]:
                continue
            if di and dj and not (freel[i + di][j] and freel[i][j + dj]):
                continue                          # no corner cutting
            ng = g + c * (1.0 + penl[a][b])
            if ng < best.get((a, b), math.inf):
                best[(a, b)] = ng
                parent[(a, b)] = cur
                heapq.heappush(heap, (ng + h(a, b), ng, (a, b)))
    return None


def _segment_free(free: np.ndarray, p, q, res=GRID) -> bool:
    n = max(2, int(np.linalg.norm(q - p) / (res * 0.5)) + 1)
    pts = p + (q - p) * np.linspace(0, 1, n)[:, None]
    ij = np.clip(np.floor(pts / res).astype(int), 0, np.array(free.shape) - 1)
    return bool(free[ij[:, 0], ij[:, 1]].all())


def _string_pull(free, pts):
    """Drop polyline vertices while the shortcut stays in free space."""
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = i + 1
        while j + 1 < len(pts) and _segment_free(free, pts[i], pts[j + 1]):
            j += 1
        out.append(pts[j])
        i = j
    return np.array(out)


def _round_corners(free, pts, cut_max):
    """Replace each interior vertex by a quadratic Bezier arc, as wide as free space allows."""
    if len(pts) < 3:
        return pts
    out = [pts[:1]]
    for k in range(1, len(pts) - 1):
        a, v, b = pts[k - 1], pts[k], pts[k + 1]
        la, lb = np.linalg.norm(v - a), np.linalg.norm(b - v)
        da, db = (v - a) / max(la, 1e-9), (b - v) / max(lb, 1e-9)
        c = min(0.48 * la, 0.48 * lb, cut_max)
        for _ in range(4):
            p0, p2 = v - da * c, v + db * c
            t = np.linspace(0, 1, max(3, int(2 * c / DS)))[:, None]
            arc = (1 - t) ** 2 * p0 + 2 * t * (1 - t) * v + t * t * p2
            ij = np.clip(np.floor(arc / GRID).astype(int), 0, np.array(free.shape) - 1)
            if free[ij[:, 0], ij[:, 1]].all() or c < 0.06:
                break
            c *= 0.5
        out.append(arc)
    out.append(pts[-1:])
    return np.concatenate(out)


def resample(pts: np.ndarray, step: float = DS) -> np.ndarray:
    """Polyline [N, 2] -> points every `step` metres along it (ends kept)."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.r_[True, seg > 1e-9]
    pts, seg = pts[keep], seg[keep[1:]]
    if len(pts) < 2:
        return pts[:1].copy()
    s = np.r_[0.0, np.cumsum(seg)]
    n = max(2, int(round(s[-1] / step)) + 1)
    q = np.linspace(0, s[-1], n)
    return np.stack([np.interp(q, s, pts[:, 0]), np.interp(q, s, pts[:, 1])], -1)


def _gauss(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 with edge padding (sigma in samples)."""
    if sigma <= 0 or len(x) < 3:
        return x.copy()
    r = int(3 * sigma) + 1
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    pad = np.concatenate([np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)])
    out = np.stack([np.convolve(pad[:, i], k, mode="valid") for i in range(pad.shape[1])], -1) \
        if x.ndim == 2 else np.convolve(pad, k, mode="valid")
    return out


def smooth_path(free_soft, free_hard, pts, cut_max=0.8):
    """Grid polyline -> smooth curve every DS metres. free_soft keeps the preferred clearance;
    free_hard is the least the body needs (corner arcs may use the margin between them)."""
    pts = _string_pull(free_soft, pts) if len(pts) > 2 else pts
    pts = resample(_round_corners(free_hard, pts, cut_max))
    sm = _gauss(pts, 4.0)
    sm[0], sm[-1] = pts[0], pts[-1]
    ij = np.clip(np.floor(sm / GRID).astype(int), 0, np.array(free_hard.shape) - 1)
    if free_hard[ij[:, 0], ij[:, 1]].all():
        pts = resample(sm)
    return pts


def _heading_curvature(xy: np.ndarray):
    if len(xy) < 2:
        return np.zeros(len(xy)), np.zeros(len(xy))
    d = np.gradient(xy, axis=0)
    th = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    th = _gauss(th, 4.0)                  # no heading jumps: the body turns over >= 10 cm
    kappa = np.abs(np.gradient(th)) / DS
    return th, _gauss(kappa, 3.0)


def _nearest_free(free, xy, max_r=1.0):
    """Nearest free cell centre (xy) to xy within max_r, or None."""
    ij = np.floor(np.asarray(xy) / GRID).astype(int)
    r = int(max_r / GRID)
    i0, j0 = max(ij[0] - r, 0), max(ij[1] - r, 0)
    win = free[i0:ij[0] + r + 1, j0:ij[1] + r + 1]
    cand = np.argwhere(win)
    if len(cand) == 0:
        return None
    c = (cand + (i0, j0) + 0.5) * GRID
    return c[np.argmin(np.linalg.norm(c - xy, axis=1))]


def _floor_path(scene: Scene, level: int, a, b, rng, cut_max):
    """Smooth path on one level from a to b (both free, or within 1 m of free space)."""
    lv = scene.levels[level]
    soft = lv.coarse
    pen = (~_dilate_coarse(soft)).astype(float) * 1.5   # cost of hugging obstacles
    fa, fb = _nearest_free(lv.free, a), _nearest_free(lv.free, b)
    if fa is None or fb is None:
        return None
    ca = tuple(np.clip((fa / (2 * GRID)).astype(int), 0, np.array(soft.shape) - 1))
    cb = tuple(np.clip((fb / (2 * GRID)).astype(int), 0, np.array(soft.shape) - 1))
    if not soft[ca]:
        ca = _nearest_cell(soft, ca)
    if not soft[cb]:
        cb = _nearest_cell(soft, cb)
    if ca is None or cb is None:
        return None
    cells = astar(soft, ca, cb, pen)
    if cells is None:
        return None
    mid = (np.array(cells, float) + 0.5) * 2 * GRID
    pts = np.concatenate([np.array([a, fa]), mid[1:-1] if len(mid) > 2 else mid[:0], np.array([fb, b])])
    return smooth_path(lv.free, lv.free, pts, cut_max)


def _nearest_cell(grid, c, r=10):
    cand = np.argwhere(grid[max(c[0] - r, 0):c[0] + r + 1, max(c[1] - r, 0):c[1] + r + 1])
    if len(cand) == 0:
        return None
    cand = cand + (max(c[0] - r, 0), max(c[1] - r, 0))
    k = np.argmin(np.abs(cand - c).sum(1))
    return tuple(cand[k])


def _dilate_coarse(free):
    """Cells at least two coarse cells (20 cm) from any blocked cell."""
    blocked = ~free
    out = blocked.copy()
    p = np.pad(blocked, 2, constant_values=True)
    n0, n1 = free.shape
    for di in range(-2, 3):
        for dj in range(-2, 3):
            out |= p[2 + di:2 + di + n0, 2 + dj:2 + dj + n1]
    return ~out


def plan_route(scene: Scene, start_xy, start_level: int, goal_xy, goal_level: int,
               rng: np.random.Generator, via=None, cut_max=None, exit_xy=None,
               final_xy=None) -> Route | None:
    """A route from start to goal, through stair flights when the levels differ; None when
    unreachable. `exit_xy`: free spot to leave a standing place by (straight line to it);
    `final_xy`: a spot beyond the (free) goal to finish on in a straight line (a seat front);
    `via`: optional waypoints on the start level (wandering)."""
    if cut_max is None:
        cut_max = float(rng.uniform(0.6, 1.6))
    # Levels form a star around the ground level (every platform has one flight to level 0).
    chain = []
    if start_level != goal_level:
        if start_level != 0:
            chain.append((_flight(scene, start_level), False))
        if goal_level != 0:
            chain.append((_flight(scene, goal_level), True))
        if any(f is None for f, _ in chain):
            return None
    legs = []
    here, level = np.asarray(start_xy, float), start_level
    lead_in = [] if exit_xy is None else [np.asarray(exit_xy, float)]
    for fl, up in chain:
        travel = fl.axis if up else -fl.axis
        entry = fl.landing(not up)
        legs.append((level, [here] + lead_in, [entry - travel * 0.5, entry]))
        legs.append(("stairs", fl, up))
        here, level = fl.landing(up), (fl.upper if up else fl.lower)
        lead_in = [here + travel * 0.5]
    tail = [np.asarray(goal_xy, float)] + ([] if final_xy is None else [np.asarray(final_xy, float)])
    legs.append((level, [here] + lead_in, tail))
    pieces, stairs = [], []
    for k, leg in enumerate(legs):
        if leg[0] == "stairs":
            fl, up = leg[1], leg[2]
            seg = resample(np.array([fl.landing(not up), fl.landing(up)]))
        else:
            lvl, head, tail_pts = leg
            # The A* part runs from the last lead-in point to the first tail point.
            a, b = head[-1], tail_pts[0]
            waypoints = [a] + ([np.asarray(v, float) for v in via] if (via is not None and k == 0) else []) + [b]
            mid = []
            for p, q in zip(waypoints[:-1], waypoints[1:]):
                part = np.array([p, q]) if np.linalg.norm(q - p) < 0.05 else _floor_path(scene, lvl, p, q, rng, cut_max)
                if part is None:
                    return None
                mid.append(part if not mid else part[1:])
            pts = np.concatenate([np.array(head[:-1]).reshape(-1, 2)] + mid + [np.array(tail_pts[1:]).reshape(-1, 2)])
            seg = resample(pts)
            # Soften the corners where straight lead-ins meet the searched path.
            sm = _gauss(seg, 8.0)
            sm[0], sm[-1] = seg[0], seg[-1]
            seg = resample(sm) if len(seg) > 3 else seg
        s0 = DS * (sum(len(p) for p in pieces) - len(pieces)) if pieces else 0.0
        if leg[0] == "stairs":
            stairs.append((s0, s0 + DS * (len(seg) - 1), leg[1], leg[2]))
        pieces.append(seg)
    xy = np.concatenate([pieces[0]] + [p[1:] for p in pieces[1:]])
    if len(xy) < 2:
        xy = np.array([xy[0], xy[0]])
    heading, kappa = _heading_curvature(xy)
    return Route(xy=xy, heading=heading, curvature=kappa, stairs=stairs)


def _flight(scene: Scene, platform_level: int) -> Flight | None:
    for f in scene.flights:
        if f.upper == platform_level:
            return f
    return None


def speed_profile(route: Route, v_max: float, accel: float, decel: float, lateral: float,
                  stair_speed: float) -> np.ndarray:
    """[N] speed at each route sample (m/s): v_max, slower in turns and on stairs, 0 at both ends."""
    n = len(route.xy)
    lim = np.minimum(v_max, np.sqrt(lateral / np.maximum(route.curvature, 1e-6)))
    s = DS * np.arange(n)
    for s0, s1, _, _ in route.stairs:
        # Slow on the flight itself (from a step before the first riser to one past the last).
        on = (s >= s0 + LANDING - 0.3) & (s <= s1 - LANDING + 0.3)
        lim[on] = np.minimum(lim[on], stair_speed)
    v = lim.copy()
    v[0] = 0.0
    for i in range(1, n):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * accel * DS))
    v[-1] = 0.0
    for i in range(n - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * decel * DS))
    return v


def timing(route: Route, v: np.ndarray, smooth_s: float = 0.2) -> np.ndarray:
    """Arc length per frame at 30 fps, from rest to rest, [F] metres; the speed is smoothed in
    time (Gaussian, `smooth_s` seconds) so accelerations ramp in and out."""
    if route.length < MIN_ROUTE:
        return np.zeros(1)
    dt = 2 * DS / np.maximum(v[1:] + v[:-1], 1e-3)
    t = np.r_[0.0, np.cumsum(dt)]
    frames = np.arange(0.0, t[-1] + 1 / FPS, 1 / FPS)
    s = np.interp(frames, t, DS * np.arange(len(v)))
    vel = np.diff(s, prepend=0.0)                     # metres per frame
    sig = smooth_s * FPS
    r = int(4 * sig) + 1
    vel = np.concatenate([np.zeros(r), vel, np.zeros(r)])
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sig) ** 2)
    vel = np.convolve(vel, k / k.sum(), mode="same")
    s = np.cumsum(vel)
    s *= route.length / s[-1]
    # Trim the leading/trailing frames where the smoothed motion has not yet started / has ended.
    first = max(int(np.argmax(s > 1e-4)) - 1, 0)
    last = min(int(np.argmax(s > route.length - 1e-4)) + 1, len(s) - 1)
    return np.clip(s[first:last + 1], 0.0, route.length)


def at(route: Route, s: np.ndarray):
    """(xy [F, 2], heading [F]) at arc lengths s."""
    q = np.clip(s / DS, 0, len(route.xy) - 1)
    i = np.arange(len(route.xy))
    xy = np.stack([np.interp(q, i, route.xy[:, 0]), np.interp(q, i, route.xy[:, 1])], -1)
    return xy, np.interp(q, i, route.heading)
