"""Furniture: chairs, stools, benches, sofas, beds, tables, cabinets, boxes to step onto and clutter,
each placed free of the rest and recording what it affords (seats, touch spots, step-ups).
`furnish` fills a room or a platform; every item draws its sizes from the builder's generator.
"""
from __future__ import annotations

import numpy as np

from .scenes import CLUTTER, FURNITURE, STEP_BOX, SceneBuilder, Seat, StepUp, TouchSpot, centred_rect


def _oriented(yaw_index, w, d):
    """Footprint size and facing for an item of width w (across) and depth d facing yaw_index*90°."""
    yaw = yaw_index * np.pi / 2
    face = np.array((np.cos(yaw), np.sin(yaw))).round()
    size = np.array((d, w)) if yaw_index % 2 == 0 else np.array((w, d))
    return size, face, yaw


def _place(b: SceneBuilder, region, size, z0, zhi, gap, against_wall_face=None, tries=30):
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
        r = centred_rect(c[0], c[1], size[0], size[1])
        if b.footprint_free(*r, z0, zhi, gap):
            return c
    return None


def _legs(b, c, size, z0, top, leg, kind=FURNITURE):
    for sx in (-1, 1):
        for sy in (-1, 1):
            lc = c + np.array((sx * (size[0] / 2 - leg / 2), sy * (size[1] / 2 - leg / 2)))
            b.add((lc[0] - leg / 2, lc[1] - leg / 2, z0), (lc[0] + leg / 2, lc[1] + leg / 2, top), kind)


def _seat_item(b: SceneBuilder, region, z0, level, kind):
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
    if kind in ("sofa", "bed"):
        wall_face = face if kind == "sofa" else np.array((-face[1], face[0]))
    c = _place(b, region, size, z0, z0 + 2.0, 0.25, against_wall_face=wall_face)
    if c is None:
        return
    # Room in front of a seat for standing up: the sitter's feet go there.
    front = c + face * (size @ np.abs(face)) / 2
    free_front = centred_rect(*(front + face * 0.45), *(np.abs(face) * 0.9 + np.abs(face[::-1]) * min(w, 1.0)))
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


def _table(b: SceneBuilder, region, z0, level):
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


def _cabinet(b: SceneBuilder, region, z0, level):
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


def _step_box(b: SceneBuilder, region, z0, level):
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


def _clutter(b: SceneBuilder, region, z0):
    rng = b.rng
    s = rng.uniform(0.1, 0.5, 2)
    h = rng.uniform(0.05, 0.5)
    wall = rng.random() < 0.6
    face = np.array([(1, 0), (-1, 0), (0, 1), (0, -1)][int(rng.integers(0, 4))], float)
    c = _place(b, region, s, z0, z0 + 2.0, 0.05 if wall else 0.4, against_wall_face=face if wall else None)
    if c is not None:
        b.add((c[0] - s[0] / 2, c[1] - s[1] / 2, z0), (c[0] + s[0] / 2, c[1] + s[1] / 2, z0 + h), CLUTTER)


def furnish(b: SceneBuilder, region, z0, level, area_scale=1.0):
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
